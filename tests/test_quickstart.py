"""The quick start, run as written: the README's block (docs/quickstart.md has the same
one) in a fresh folder, through the installed ``workbench`` script. Every output line the
README and docs/quickstart.md quote is printed by it (a quoted line ending in ``...`` is
the start of a printed line), the fit they state in words is the one printed, and the
files they name are written and reload."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from workbench.ident.data.measurements import load_measurement
from workbench.model.params import Parameters

ROOT = Path(__file__).resolve().parents[1]
PAGES = {"README.md": ROOT / "README.md", "docs/quickstart.md": ROOT / "docs" / "quickstart.md"}
MARKER = "<!-- quick start: tests/test_quickstart.py runs this block -->"
#: "dry friction found, alpha fit 72.49 % -> 99.88 %" in the pages' prose
STATED_FIT = re.compile(r"alpha fit\s+([\d.]+) %\s+->\s+([\d.]+) %")


def quickstart(page: Path) -> tuple[str, list[str], str]:
    """The shell block after the marker, the quoted output lines (the text blocks after it
    in the same section, indentation removed) and the section's text."""
    text = page.read_text()
    assert MARKER in text, f"{page.name} has no line {MARKER!r}"
    # the section of the marker: up to the next heading of level 2
    rest = text.split(MARKER, 1)[1].split("\n## ", 1)[0]
    shell = re.search(r"```sh\n(.*?)```", rest, re.S)
    assert shell, f"{page.name}: no ```sh block after the marker"
    quoted = [ln.strip() for b in re.findall(r"```text\n(.*?)```", rest[shell.end():], re.S)
              for ln in b.splitlines() if ln.strip()]
    return shell.group(1), quoted, text


def test_the_readme_and_the_page_run_the_same_block():
    (sh_readme, q_readme, _), (sh_page, q_page, _) = (quickstart(p) for p in PAGES.values())
    assert sh_page == sh_readme, "docs/quickstart.md and README.md show different quick starts"
    # simulate, compare, diagnose --auto, compare with the written model
    cmds = [ln.split()[1] for ln in sh_readme.splitlines() if ln.startswith("workbench ")]
    assert cmds == ["simulate", "compare", "diagnose", "compare"]
    out = re.search(r"--auto --out (\S+)", sh_readme).group(1)
    assert f"--params {out}/model.toml" in sh_readme.splitlines()[-1]
    assert len(q_readme) >= 4 and len(q_page) >= 8


def _printed(line: str, printed: set[str]) -> bool:
    if line.endswith(" ..."):
        return any(p.startswith(line[:-4]) for p in printed)
    return line in printed


@pytest.mark.slow     # about 1 min on a quiet machine: diagnose --auto on 10 s at 500 Hz
def test_quickstart_runs_as_written(tmp_path):
    shell, _, _ = quickstart(PAGES["README.md"])
    exe = Path(sys.executable).parent
    if not (exe / "workbench").is_file():
        pytest.skip(f"no installed workbench script beside {sys.executable}")
    env = dict(os.environ, PATH=f"{exe}{os.pathsep}{os.environ.get('PATH', '')}")
    res = subprocess.run(["bash", "-e", "-c", shell], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=1200)
    assert res.returncode == 0, res.stderr[-3000:]
    printed = {ln.strip() for ln in res.stdout.splitlines()}
    initial = re.search(r"^Initial fit: alpha ([\d.]+) %", res.stdout, re.M).group(1)
    final = re.search(r"^Final fit: alpha ([\d.]+) %", res.stdout, re.M).group(1)
    assert re.search(r"^Verdict: found joint_coulomb", res.stdout, re.M), res.stdout
    for name, page in PAGES.items():
        _, quoted, text = quickstart(page)
        for line in quoted:
            assert _printed(line, printed), \
                f"{name} quotes {line!r}, which the commands did not print; their " \
                f"output:\n{res.stdout}"
        for m in STATED_FIT.finditer(text):
            assert m.groups() == (initial, final), \
                f"{name} says {m.group(0)!r}; the commands printed {initial} % -> {final} %"
    # the files the pages name; the first rows of run.csv as docs/quickstart.md shows them
    meas = load_measurement(tmp_path / "run.csv")
    head = "\n".join((tmp_path / "run.csv").read_text().splitlines()[:3])
    assert f"```text\n{head}\n```" in PAGES["docs/quickstart.md"].read_text()
    model = Parameters.load(tmp_path / "diag" / "model.toml")
    assert "joint_coulomb" in model.effects and model.sim["quant_alpha"] > 0
    for f in ("before/compare.png", "before/series.csv", "after/series.csv",
              "diag/history.png"):
        assert (tmp_path / f).stat().st_size > 0, f
    assert meas.n == 5000
