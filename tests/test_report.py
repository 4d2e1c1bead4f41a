"""Design-review report: PDF structure, title-page numbers, failing and crashing stages."""

from __future__ import annotations

import json
import re
import unicodedata

import pytest
from pypdf import PdfReader

from workbench.commands import main
from workbench.errors import SolverError
from workbench.report import build as rb


def _text(path):
    r = PdfReader(str(path))
    # Typst typesets straight quotes as typographic ones
    return r, "\n".join(p.extract_text() for p in r.pages).replace("\u2019", "'")


def _plain(text):
    """PDF text with the math letters, signs and relations read back as ASCII."""
    t = unicodedata.normalize("NFKC", text)
    for a, b in (("\u2212", "-"), ("\u2264", "<="), ("\u2265", ">="), ("\u03b1", "alpha"),
                 ("\u03b3", "gamma"), ("\u00d7", "x")):
        t = t.replace(a, b)
    return " ".join(t.split())


#: ASCII exponents and e-notation a typeset document must not show.
ASCII_MATH = re.compile(r"10\^|\w\^-?\d|\^T\b|\d(?:\.\d+)?e[-+]\d")
#: An en or em dash right before an option name: "--params" typeset as a dash.
MANGLED_OPTION = re.compile(r"[\u2013\u2014][a-z]")


def typeset_problems(pdf, figure_stems, source=""):
    """What a reviewer would call not typeset in a built PDF (empty: none).

    The lines of the raw blocks of the Typst ``source`` (commands, a parameter file to
    copy) are left out: they are meant to be literal.
    """
    _, text = _text(pdf)
    for block in re.findall(r"```\w*\n(.*?)```", source, re.S):
        for line in block.splitlines():
            if line.strip():
                text = text.replace(line.strip(), "")
    problems = [f"ASCII math {m.group(0)!r} in {text[max(0, m.start() - 40):m.end() + 40]!r}"
                for m in ASCII_MATH.finditer(text)]
    problems += [f"mangled option {text[max(0, m.start() - 30):m.end() + 20]!r}"
                 for m in MANGLED_OPTION.finditer(text)]
    stems = {s.replace("_", " ").lower() for s in figure_stems} | {s.lower() for s in figure_stems}
    for m in re.finditer(r"Figure \d+: ([^\n]*)", text):
        cap = m.group(1).strip().rstrip(".")
        if cap.lower() in stems or len(cap.split()) < 5:
            problems.append(f"caption is a file name or a label: {m.group(0)!r}")
    return problems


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
    flat = _plain(title)
    assert str(n["seed"]) in flat
    for system in ("controller", "observer"):
        assert f"{system}: certified on |alpha| <= {n[f'certified_alpha_max_{system}']:.4f} rad" in flat
    # one sign convention: positive when the GP is better, as in the JSON
    assert "positive when the GP is better" in flat
    assert f"GP against observer: {n['reduction_percent']:+.1f} %" in flat
    assert f"(pipeline {n['best_pipeline']}," in flat
    assert f"{n['reduction_percent_best']:+.1f} %" in flat
    # every stage has its line on the title page
    for s in meta["sections"]:
        if s["title"] != "Reproduction":
            assert s["verdict"] and s["title"] in flat, s["title"]


def test_pdf_is_typeset(report):
    """No ASCII exponents, no option names set with dashes, no file-name captions."""
    pdf, meta = report
    stems = [f.rsplit("/", 1)[-1].rsplit(".", 1)[0] for f in meta["figures"]]
    assert typeset_problems(pdf, stems) == []


def test_one_sign_and_every_nan_says_why(report):
    pdf, meta = report
    flat = _plain(_text(pdf)[1])
    n = meta["title_numbers"]
    red = n["reduction_percent"]
    # the same number never appears with the other sign
    assert f"{-red:+.1f} %" not in flat.replace(f"{red:+.1f} %", "")
    assert not re.search(r"(?<!\S)nan(?!\S)", flat, re.I), "a nan without its reason"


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
    # the title page gives the measurement finding
    title = _plain(PdfReader(str(res.pdf)).pages[0].extract_text())
    assert "Model versus measurements" in title
    assert f"{n['data1_file']}: missing effect(s) found and added:" in title
    stems = [f.rsplit("/", 1)[-1].rsplit(".", 1)[0] for s in res.sections for f in s.figures]
    assert typeset_problems(res.pdf, stems, res.typst_source) == []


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


# ---------------------------------------------------------------- typesetting of prose
def _compile_text(tmp_path, markup):
    import typst

    src = tmp_path / "t.typ"
    src.write_text("#set page(width: 30cm, height: auto)\n" + markup)
    pdf = tmp_path / "t.pdf"
    pdf.write_bytes(typst.compile(str(src)))
    return _text(pdf)[1]


def test_prose_typesets_numbers_formulas_and_commands(tmp_path):
    from workbench.report.typst_math import typst_prose

    text = ("Run workbench robustness --params NOMINAL --truth TRUTH, then --seed=3. "
            "V = x^T P x with A^T P + P A <= -2 (gamma + margin) P = -2 x 6.528e-05 P and "
            "||x(t)|| <= 80.36 exp(-6.528e-05 t) ||x(0)|| on |alpha| <= 0.7570 rad; "
            "tau_R in rad/s^2, error 3.342e-14, 1e-06 m, plant.rail_length and joint_coulomb.")
    out = _compile_text(tmp_path, typst_prose(text))
    flat = " ".join(out.split())
    assert "--params NOMINAL --truth TRUTH" in flat and "--seed=3" in flat
    assert not ASCII_MATH.search(out) and not MANGLED_OPTION.search(out)
    assert "rad/s²" in flat and "plant.rail_length" in flat and "joint_coulomb" in flat
    assert "10−14" in flat.replace(" ", "") and "≤" in flat      # typeset, not ASCII


def test_prose_survives_any_text(tmp_path):
    """Whatever a message holds (markup characters, dashes, quotes), it compiles and reads
    back with its options intact."""
    from workbench.report.typst_math import typst_prose

    nasty = ["a #b $c$ *d* _e_ @f <g> [h] `i` ~j \\k = l / m - n . o ' p \" q + r",
             "--- -- - ... 'quoted' \"double\" 1e+04 1E-3 x^2 (a)^(b) |x|| ||",
             "A_Ocl(alpha) k_R^T c^T(alpha) lambda_max(A + A^T) = 377.9 > 0 at alpha = 0.75",
             "si(alpha) = sin(alpha)/alpha, (eps ||A||)^(1/4), 10^-14, 3.3 x 10^-5",
             "use `workbench certify --system both` or --out=dir/; e_k, W_k, E_up, v_max"]
    out = _compile_text(tmp_path, "\n\n".join(typst_prose(t) for t in nasty))
    flat = " ".join(out.split())
    assert "--system both" in flat and "--out=dir/" in flat
    assert not MANGLED_OPTION.search(out)
    assert not re.search(r"10\^|\d\^|\^T", out)
