"""The documentation in docs/ stays true: the pages of mkdocs.yml exist and every page is in
it, links resolve, the generated parts render (the studies' tables, the import contract,
the effect library), the code constants the pages quote are the values in force, the
equation table cites files and names that exist, and, with the docs extra installed, the
site builds in strict mode."""

from __future__ import annotations

import importlib
import importlib.util
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from workbench.verify.printed import PRINTED_TEXT

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
STUDIES = ROOT / "reports" / "studies"
DATA = Path(__file__).resolve().parent / "data"


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


hooks = _load("docs_hooks", DOCS / "hooks.py")
gen_trust = _load("gen_trust", DOCS / "gen_trust.py")
commit_study = _load("commit_study", ROOT / "analyses" / "commit_study.py")


def nav_pages() -> list[str]:
    """Every page the nav of mkdocs.yml names (``- Title: page.md``)."""
    return re.findall(r"^\s*-\s[^:\n]+:\s+(\S+\.md)\s*$", (ROOT / "mkdocs.yml").read_text(),
                      re.M)


def pages() -> dict[str, str]:
    """docs/*.md by path relative to docs/."""
    return {str(p.relative_to(DOCS)): p.read_text() for p in sorted(DOCS.rglob("*.md"))}


def slug(heading: str) -> str:
    """The anchor mkdocs's toc gives a heading (its default slugify)."""
    text = re.sub(r"<[^>]+>|`", "", heading).strip().lower()
    text = re.sub(r"[^\w\s-]", "", text)
    return re.sub(r"[-\s]+", "-", text)


def anchors(text: str) -> set[str]:
    return {slug(h) for h in re.findall(r"^#+ (.+)$", text, re.M)}


# ---- the site's structure ------------------------------------------------------------

def test_every_nav_page_exists_and_every_page_is_on_the_site():
    nav = nav_pages()
    generated = set(hooks.reference_pages())
    assert len(nav) == len(set(nav)), "a page is in the nav twice"
    for p in nav:
        assert (DOCS / p).is_file() or p in generated, f"mkdocs.yml names {p}, which is no page"
    assert generated <= set(nav), f"reference pages not in the nav: {generated - set(nav)}"
    # a page the nav does not name is listed under "More" by the build (docs/hooks.py)
    import yaml

    cfg = yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=yaml.BaseLoader)
    assert hooks.nav_pages(cfg["nav"]) == nav
    assert set(hooks.unlisted(cfg["nav"])) == set(pages()) - set(nav)


def test_a_page_not_in_the_nav_is_listed_under_more():
    nav = [{"Home": "index.md"}]
    extra = hooks.unlisted(nav)
    assert "trust.md" in extra and extra["trust.md"] == "How far to trust workbench diagnose"
    cfg = hooks.on_config({"nav": nav})
    assert cfg["nav"][-1]["More"][0] == {extra[next(iter(extra))]: next(iter(extra))}


def test_every_package_has_a_reference_page_with_every_module():
    ref = hooks.reference_pages()
    for pkg in hooks.contract()["packages"]:
        text = ref[f"reference/{pkg}.md"]
        base = ROOT / "workbench" / pkg
        files = sorted(base.rglob("*.py")) if base.is_dir() else [base.with_suffix(".py")]
        for f in files:
            if f.stem == "__init__":
                continue
            mod = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            assert f"::: {mod}\n" in text, f"{mod} is missing from reference/{pkg}.md"


def test_links_between_pages_resolve():
    all_pages = pages()
    checked = 0
    for name, text in all_pages.items():
        here = (DOCS / name).parent
        for link in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+://", link):
                continue
            path, _, anchor = link.partition("#")
            target = (here / path).resolve() if path else (DOCS / name).resolve()
            rel = str(target.relative_to(DOCS)) if target.is_relative_to(DOCS) else None
            assert rel is not None, f"{name} links {link}, outside docs/"
            assert rel in all_pages or rel in hooks.reference_pages(), \
                f"{name} links {link}, which is no page"
            if anchor and rel in all_pages:
                assert anchor in anchors(all_pages[rel]), \
                    f"{name} links {link}: {rel} has no heading with that anchor"
            checked += 1
    assert checked > 10


def test_readme_links_into_docs_have_their_anchors():
    for link in re.findall(r"\]\((docs/[^)\s]+)\)", (ROOT / "README.md").read_text()):
        path, _, anchor = link.partition("#")
        if anchor:
            assert anchor in anchors((ROOT / path).read_text()), f"README.md links {link}"


# ---- the generated parts -------------------------------------------------------------

def test_every_marker_renders():
    for name, text in pages().items():
        out = hooks.fill(text)
        assert "<!-- studies:" not in out and "<!-- generated:" not in out, name


def test_unknown_marker_fails_the_build():
    with pytest.raises(ValueError, match="expected one of"):
        hooks.fill("<!-- generated: nonsense -->")
    with pytest.raises(ValueError, match="expected one of"):
        hooks.fill("<!-- studies: nonsense -->")


def test_architecture_page_shows_the_contract_the_test_enforces():
    text = hooks.fill((DOCS / "architecture.md").read_text())
    for pkg, deps in hooks.contract()["packages"].items():
        row = re.search(rf"^\| `{pkg}` \| (.*) \|$", text, re.M)
        assert row, f"no row for {pkg}"
        assert set(re.findall(r"`(\w+)`", row.group(1))) == set(deps)
    for pkg, subs in hooks.contract().get("subpackages", {}).items():
        for sub, deps in subs.items():
            row = re.search(rf"^\| `{pkg}\.{sub}` \| (.*) \|$", text, re.M)
            assert row, f"no row for {pkg}.{sub}"
            assert set(re.findall(r"`([\w.]+)`", row.group(1))) == {f"{pkg}.{d}" for d in deps}


def test_effects_table_lists_the_library():
    from workbench.model.effects import DEFAULT_LIBRARY

    text = hooks.fill((DOCS / "parameters.md").read_text())
    for name in DEFAULT_LIBRARY.names():
        assert re.search(rf"^\| `{name}` \|", text, re.M), f"{name} is not in the table"


QUOTED = re.compile(r"`([a-z_]+)\.([A-Za-z_][\w.]*)` = (-?\d[\d.]*(?:e-?\d+)?)")


def _module(short: str):
    hits = [p for p in (ROOT / "workbench").rglob(f"{short}.py")]
    assert len(hits) == 1, f"`{short}.` names {len(hits)} modules; expected one"
    return importlib.import_module(".".join(hits[0].relative_to(ROOT).with_suffix("").parts))


def test_quoted_constants_are_the_values_in_force():
    n = 0
    for name, text in pages().items():
        for mod, attr, value in QUOTED.findall(text):
            obj = _module(mod)
            for part in attr.split("."):
                obj = getattr(obj, part)
            assert float(obj) == pytest.approx(float(value), rel=1e-12), \
                f"{name}: `{mod}.{attr}` = {value}, but the code has {obj}"
            n += 1
    assert n >= 15


# ---- the studies ---------------------------------------------------------------------

def test_committed_studies_record_command_seed_and_commit():
    studies = gen_trust.load(STUDIES)
    assert studies, "reports/studies/ holds no study"
    for name, s in studies:
        assert "command" in s and "commits" in s and all(
            isinstance(r, list) for r in s.get("runs", [])), \
            f"{name}: not a compact study; put it here with python analyses/commit_study.py"
        assert s["command"].startswith("python analyses/"), name
        assert s["seed"] is not None, name
        assert s["commits"] and all(re.fullmatch(r"[0-9a-f]{7,40}", c) for c in s["commits"]), \
            f"{name}: commits {s['commits']}; expected the commit ids of clean checkouts"


def _git(*args) -> subprocess.CompletedProcess | None:
    if shutil.which("git") is None:
        return None
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)


def test_committed_studies_commits_are_in_the_history():
    r = _git("rev-parse", "--is-shallow-repository")
    if r is None or r.returncode != 0 or r.stdout.strip() != "false":
        pytest.skip("not a full git checkout: the studies' commits cannot be looked up")
    for name, s in gen_trust.load(STUDIES):
        for c in s["commits"]:
            assert _git("merge-base", "--is-ancestor", c, "HEAD").returncode == 0, \
                f"{name}: commit {c} is not in this checkout's history"


def test_trust_page_tables_come_from_the_studies():
    text = hooks.fill((DOCS / "trust.md").read_text())
    for name, s in gen_trust.load(STUDIES):
        assert f"reports/studies/{name}.json" in text
        assert s["command"] in text
    conf = json.loads((STUDIES / "ident_confusion.json").read_text())
    assert f"Right answer: {conf['correct']} of {conf['total']}" in text


def test_calibration_output_compacts_and_renders(tmp_path):
    # the JSON analyses/ident_calibration.py writes (a --quick run), as the lead's study
    # will come: compacted by commit_study.py, then rendered like a committed study
    full = json.loads((DATA / "ident-calibration-quick.json").read_text())
    home = tmp_path / "studies"
    assert commit_study.main([str(DATA / "ident-calibration-quick.json"), "--home", str(home),
                              "--name", "cal"]) == 0
    small = json.loads((home / "cal.json").read_text())
    assert small["command"] == full["settings"]["command"]
    assert small["rows"] == full["rows"] and len(small["runs"]) == len(full["runs"])
    assert small["commits"] == {full["settings"]["commit"]: len(full["runs"])}
    md = gen_trust.render("ident_calibration", home)
    for r in full["rows"]:
        assert f"| {r['truth']} | {r['rate']} |" in md
        assert f"{r['count']} of {r['runs']}" in md
    assert full["settings"]["command"] in md
    # compacting a compact study gives it back; a second time is refused without --force
    assert commit_study.compact(small, "x")["runs"] == small["runs"]
    with pytest.raises(SystemExit):
        commit_study.main([str(DATA / "ident-calibration-quick.json"), "--home", str(home),
                           "--name", "cal"])


def test_merged_calibration_lists_its_parts(tmp_path):
    full = json.loads((DATA / "ident-calibration-quick.json").read_text())
    part = {**full, "settings": {**full["settings"], "commit": "1234abc", "command": "a"}}
    cal = _load("ident_calibration", ROOT / "analyses" / "ident_calibration.py")
    merged = cal.merge([(full, "one.json", None), (part, "two.json", None)])
    merged = {"study": "ident_calibration", **merged,
              "rows": cal.summarise(merged["runs"])}
    merged["settings"]["command"] = "python analyses/ident_calibration.py --merge one two"
    home = tmp_path / "studies"
    home.mkdir()
    (home / "m.json").write_text(commit_study.dumps(commit_study.compact(merged, "m")))
    md = gen_trust.render("ident_calibration", home)
    assert "part `one.json`" in md and "part `two.json`" in md and "`1234abc`" in md
    assert f"made again by a later part: {len(full['runs'])} runs" in md


def test_a_study_without_its_command_needs_one(tmp_path):
    s = json.loads((DATA / "ident-calibration-quick.json").read_text())
    s["settings"].pop("command")
    with pytest.raises(ValueError, match="--command"):
        commit_study.compact(s, "x")
    assert commit_study.compact(s, "x", command="python analyses/x.py")["command"] == \
        "python analyses/x.py"


def _fake_encoder_study(monkeypatch, errors):
    """The JSON analyses/encoder_sweep.py writes, with every ablation replaced by the
    median max errors ``errors(point_name) -> {row: metres}`` (two seeds)."""
    from workbench.studies.experiment import ABLATION_ROWS

    es = _load("encoder_sweep", ROOT / "analyses" / "encoder_sweep.py")
    names = iter(p["name"] for p in es.points())

    class Fake:
        def __init__(self, name):
            self.e = errors(name)

        def to_dict(self):
            t = {r: {"max_tracking_error": self.e.get(r, 0.005), "rms_tracking_error": 1e-3,
                     "gp_rmse_slow_vs_true": 0.1} for r in ABLATION_ROWS}
            return {"ablation": t, "ablation_spread": {r: {"max_tracking_error": {
                        "q25_q75": [0.0, 1.0], "n": 2}} for r in ABLATION_ROWS},
                    "ablation_per_seed": {r: [{"seed": 1, "max_tracking_error": 2.0},
                                              {"seed": 0, "max_tracking_error": 1.0}]
                                          for r in ABLATION_ROWS},
                    "best_pipeline": min((r for r in es.PIPELINES),
                                         key=lambda r: t[r]["max_tracking_error"]),
                    "failed": [], "law_fit": {"viscous": -0.03, "coulomb": -0.5,
                                              "epsilon": 0.05, "q_r": 1.0,
                                              "tau_rmse_slow": 0.01,
                                              "tau_coverage_2sigma": 0.9, "per_seed": []}}

    monkeypatch.setattr(es, "ablation", lambda prm, seeds: Fake(next(names)))
    study = es.run(2, "python analyses/encoder_sweep.py --seeds 2")
    return es, study


def test_encoder_study_compacts_and_renders(tmp_path, monkeypatch):
    # the claim holds for greybox from 8192 counts on (3 mm against an observer of 6 mm and
    # an oracle of 2.9 mm), never for paper (6.5 mm); 4096 counts: greybox 4 mm misses it
    def errors(name):
        fine = name in ("ideal", "counts=8192", "counts=16384", "counts=40000",
                        "counts=65536") or name.startswith("noise")
        return {"observer": 0.006, "oracle": 0.0029, "paper": 0.0065,
                "greybox": 0.003 if fine else 0.004}

    es, study = _fake_encoder_study(monkeypatch, errors)
    assert study["from_resolution"]["greybox"] == 8192
    assert study["from_resolution"]["paper"] is None
    # the realistic encoder's point is --realistic-sensors exactly
    real = next(p for p in study["points"] if p["name"] == "counts=40000")
    from workbench.studies.experiment import REALISTIC_SENSORS

    assert real["sensors"] == REALISTIC_SENSORS
    src = tmp_path / "encoder_sweep.json"
    study["commit"] = "1234abc"
    src.write_text(json.dumps(study))
    home = tmp_path / "studies"
    assert commit_study.main([str(src), "--home", str(home)]) == 0
    small = json.loads((home / "encoder_sweep.json").read_text())
    assert small["seed"] == 0 and small["commits"] == {"1234abc": 2 * len(study["points"])}
    pt = next(p for p in small["points"] if p["name"] == "counts=4096")
    assert pt["rows"]["greybox"][:4] == [0.004, 0.0, 1.0, 2]
    assert pt["per_seed_max_error"]["greybox"] == [1.0, 2.0]       # in seed order
    assert pt["verdicts"]["greybox"][2] is False
    np_below = 100 * (0.006 - 0.003) / 0.006
    assert small["points"][0]["verdicts"]["greybox"][:2] == pytest.approx(
        [np_below, 100 * (0.003 - 0.0029) / 0.0029])
    head = gen_trust.render("encoder_sweep-headline", home)
    assert "ideal sensors: best pipeline `greybox`, 3.00 mm, 50 % below" in head
    assert "the claim is met" in head and "not met" not in head
    enc = gen_trust.render("encoder_sweep-encoders", home)
    assert "| 4096 (0.00153 rad) | 6.00 | 2.90 | `greybox` | 6.50 (+8 % / +124 %) |" in enc
    assert "3.00 (-50 % / +3 %) **meets**" in enc and "4.00 (-33 % / +38 %) |" in enc
    res = gen_trust.render("encoder_sweep-resolution", home)
    assert "- `greybox`: from 8192 counts per revolution" in res
    assert "- `paper`: at none of the encoders of the study" in res
    assert "| 1024 | -0.0300 | -0.5000 | 0.05 |" in gen_trust.render("encoder_sweep-law", home)
    assert "0.0001" in gen_trust.render("encoder_sweep-noise", home)
    assert "`reports/studies/encoder_sweep.json`" in gen_trust.render("index", home)
    with pytest.raises(ValueError, match="PART one of"):
        gen_trust.render("encoder_sweep-nonsense", home)
    # a study made from code no commit holds is refused
    study["commit"] = "1234abc+dirty"
    src.write_text(json.dumps(study))
    with pytest.raises(SystemExit):
        commit_study.main([str(src), "--home", str(home), "--name", "other"])


def test_gp_page_tables_come_from_the_committed_encoder_study():
    studies = dict(gen_trust.load(STUDIES))
    text = hooks.fill((DOCS / "gp.md").read_text())
    if "encoder_sweep" not in studies:
        assert "No encoder study of the GP pipelines" in text
        return
    s = studies["encoder_sweep"]
    assert s["command"] in text and "<!-- studies:" not in text
    from workbench.studies.experiment import REALISTIC_SENSORS

    real = next(p for p in s["points"] if p["value"] == s["settings"]["realistic_counts"])
    assert real["sensors"] == REALISTIC_SENSORS      # the point is --realistic-sensors
    assert next(p for p in s["points"] if p["name"] == "ideal")["sensors"] == {}
    for p in s["points"]:
        best = p["best_pipeline"]
        assert f"`{best}`" in text
        assert f"{1e3 * p['rows'][best][0]:.2f} (" in text


def test_no_study_yet_says_how_to_make_one(tmp_path):
    assert "is committed yet" in gen_trust.render("ident_calibration", tmp_path)


# ---- the equation table (moved from the README) --------------------------------------

def equation_rows() -> list[list[str]]:
    text = (DOCS / "architecture.md").read_text()
    m = re.search(r"\| eq\. \| derived or declared \|[^\n]*\n\|[- |]+\n((?:\|[^\n]*\n)+)", text)
    assert m, "docs/architecture.md has no equation table (| eq. | derived or declared | ...)"
    return [[c.strip() for c in row.strip().strip("|").split("|")]
            for row in m.group(1).strip().splitlines()]


def span(cell: str) -> range:
    a, _, b = cell.strip("()").partition(")-(")
    return range(int(a), int(b or a) + 1)


def test_every_transcribed_equation_has_a_row():
    rows = equation_rows()
    for key in PRINTED_TEXT:
        n = int(key.split(".")[0])
        row = next((r for r in rows if n in span(r[0])), None)
        assert row is not None, f"equation ({n}) has no row"
        assert f"({n})" in row[2], f"({n}) is transcribed in verify/printed.py: say so in its row"


def test_cited_files_and_names_exist():
    cited = 0
    for row in equation_rows():
        for cell in row[1:]:
            current = None
            for tok in re.findall(r"`([^`]+)`", cell):
                if tok.endswith(".py"):
                    current = ROOT / tok if tok.startswith("tests/") else ROOT / "workbench" / tok
                    assert current.is_file(), f"{tok} does not exist"
                    continue
                assert current is not None, f"{tok!r} cited without a file"
                assert re.search(rf"\b{re.escape(tok)}\b", current.read_text()), \
                    f"{tok!r} does not occur in {current.relative_to(ROOT)}"
                cited += 1
    assert cited > 30


def test_test_names_cited_in_the_pages_exist():
    n = 0
    for name, text in pages().items():
        for path, test in re.findall(r"`(tests/test_\w+\.py)::(\w+)`", text):
            assert re.search(rf"def {test}\(", (ROOT / path).read_text()), \
                f"{name} cites {path}::{test}, which does not exist"
            n += 1
    assert n >= 5


# ---- the build -----------------------------------------------------------------------

def _have_docs_extra() -> bool:
    return all(importlib.util.find_spec(m) for m in ("mkdocs", "mkdocstrings_handlers",
                                                     "material"))


@pytest.mark.skipif(not _have_docs_extra(),
                    reason="the docs extra is not installed (python -m pip install -e '.[docs]')")
def test_site_builds_in_strict_mode(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                        str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                       env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    trust = (tmp_path / "site" / "trust" / "index.html").read_text()
    assert "ident_confusion" in trust and "<table>" in trust
    assert (tmp_path / "site" / "reference" / "ident" / "index.html").is_file()


def test_sphinx_roles_and_literal_markers_are_cleaned_from_the_reference():
    html = "<p>see :func:<code>diagnose</code> and :py:attr:<code>x</code>, as::</p>"
    assert hooks.clean_html(html) == "<p>see <code>diagnose</code> and <code>x</code>, as:</p>"


def _subparsers():
    from workbench import commands as cli

    parser = cli.build_parser()
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return action.choices


def test_commands_page_lists_every_command_with_options_that_exist():
    from workbench import commands as cli

    text = (DOCS / "commands.md").read_text()
    rows = re.findall(r"^\| `workbench ([\w-]+)([^`]*)` \|", text, re.M)
    assert {c for c, _ in rows} == set(cli.COMMANDS), "docs/commands.md: one row per command"
    subs = _subparsers()
    for cmd, synopsis in rows:
        known = set(subs[cmd]._option_string_actions)
        for opt in re.findall(r"--[\w-]+", synopsis):
            assert opt in known, f"docs/commands.md: workbench {cmd} has no option {opt}"


def test_python_examples_import_what_exists():
    # the import lines of every Python example in the README and the pages
    texts = [(ROOT / "README.md").read_text(), *pages().values()]
    lines = [ln.split("#")[0].strip() for t in texts
             for block in re.findall(r"```python\n(.*?)```", t, re.S)
             for ln in block.splitlines() if ln.startswith(("from workbench", "import workbench"))]
    assert len(lines) >= 10
    for ln in lines:
        exec(ln, {})    # noqa: S102 - an import line of our own docs
