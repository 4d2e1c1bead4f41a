"""Design-review report: PDF structure, title-page numbers, failing and crashing stages."""

from __future__ import annotations

import json

import pytest
from pypdf import PdfReader

from workbench.cli import main
from workbench.errors import SolverError
from workbench.report import build as rb


def _text(path):
    r = PdfReader(str(path))
    # Typst typesets straight quotes as typographic ones
    return r, "\n".join(p.extract_text() for p in r.pages).replace("\u2019", "'")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("rep")
    pdf, js = d / "design-review.pdf", d / "r.json"
    assert main(["report", "--out", str(pdf), "--json", str(js)]) == 0
    return pdf, json.loads(js.read_text())


def test_pdf_structure_and_sections(report):
    pdf, meta = report
    reader, text = _text(pdf)
    assert len(reader.pages) == meta["pages"] >= 5
    for s in meta["sections"]:
        assert s["title"] in text, s["title"]
        assert s["status"] == "ok"
    assert "Design review" in reader.pages[0].extract_text()
    assert meta["figures"] and all(f.endswith(".svg") for f in meta["figures"])


def test_title_page_numbers_match_json(report):
    pdf, meta = report
    reader, _ = _text(pdf)
    title = reader.pages[0].extract_text()
    n = meta["title_numbers"]
    assert f"finds {n['audit_fails']} printed items that fail" in title
    assert f"{n['audit_holds']} that hold" in title
    flat = " ".join(title.replace("\u2212", "-").split())    # Typst sets '-' as a minus sign
    assert str(n["seed"]) in flat
    for system in ("controller", "observer"):
        assert f"|alpha| <= {rb.fmt(n[f'certified_alpha_max_{system}'])} rad" in flat
    assert f"by {-n['reduction_percent']:+.1f} %" in flat
    assert f"(pipeline {n['best_pipeline']}," in flat
    assert f"{-n['reduction_percent_best']:+.1f} %" in flat


def test_failing_stage_is_reported_on_title_page(tmp_path):
    def infeasible(ctx):
        raise SolverError("no common quadratic Lyapunov function for |alpha| <= 1.4")

    res = rb.build_report(out=tmp_path / "r.pdf",
                          stages=[("parameters", rb.stage_parameters), ("certificates", infeasible)])
    title = PdfReader(str(res.pdf)).pages[0].extract_text()
    assert "FAILED STAGES" in title and "no common quadratic" in title
    assert [s.status for s in res.sections][:2] == ["ok", "failed"]


def test_crashing_stage_leaves_earlier_report_untouched(tmp_path):
    out = tmp_path / "r.pdf"
    rb.build_report(out=out, stages=[("parameters", rb.stage_parameters)])
    before = out.read_bytes()

    def crash(ctx):
        raise RuntimeError("bug in a stage")

    with pytest.raises(RuntimeError, match="bug in a stage"):
        rb.build_report(out=out, stages=[("parameters", rb.stage_parameters), ("x", crash)])
    assert out.read_bytes() == before


def test_output_must_be_pdf(tmp_path):
    from workbench.errors import OptionError

    with pytest.raises(OptionError, match="must end in .pdf"):
        rb.build_report(out=tmp_path / "r.txt", stages=[])


def test_data_pages(tmp_path):
    from importlib.resources import files

    from workbench.model.params import Parameters

    data = files("workbench") / "data"
    prm = Parameters.load(data / "multiarm_freeswing_authors.toml")
    res = rb.build_report(prm, out=tmp_path / "d.pdf", data=[str(data / "multiarm_freeswing_excerpt.csv")],
                          columns="t=t,alpha=alpha",
                          stages=[("parameters", rb.stage_parameters), ("data", rb.stage_data)])
    _, text = _text(res.pdf)
    assert "Model versus measurements" in text and "joint_coulomb" in text
    n = res.title_numbers
    assert n["data1_fit_final"]["alpha"] > n["data1_fit_initial"]["alpha"]


def test_robustness_section_when_the_truth_differs_from_the_nominal(tmp_path):
    from workbench.model.params import Parameters

    prm = Parameters.default()
    prm.set_effect("input_delay", {"d": 0.003})
    stages = [("parameters", rb.stage_parameters), ("robustness", rb.stage_robustness)]
    res = rb.build_report(prm, out=tmp_path / "r.pdf", stages=stages)
    _, text = _text(res.pdf)
    assert "Robustness to the truth model" in text and "input_delay" in text
    assert res.title_numbers["delay_margin_simulated_s"]["observer"] > 0
    # no truth beyond the nominal plant: no section
    res2 = rb.build_report(Parameters.default(), out=tmp_path / "n.pdf", stages=stages)
    assert [s.title for s in res2.sections if "Robustness" in s.title] == []
