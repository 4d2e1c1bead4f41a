"""The README is a short user guide that stays true: the two commands as CI runs them, a
quick start whose command lines the CLI accepts, every command in the table, the exit
codes the CLI uses, links that resolve, and no lab notebook (length, commit ids)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from workbench import commands as cli

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()

REPORT_COMMAND = ("python3 -m venv .venv && . .venv/bin/activate && python -m pip install -e . "
                  "&& workbench report")
TEST_COMMAND = ("python3 -m venv .venv && . .venv/bin/activate && python -m pip install -q -e "
                "'.[test]' && python -m pytest -q")
DOCS_COMMAND = "python -m pip install -q -e '.[docs]' && mkdocs build --strict"


def section(title: str, text: str = README) -> str:
    """The text under the heading ``title`` up to the next heading of its level or above."""
    m = re.search(rf"^(#+) {re.escape(title)}\s*$", text, re.M)
    assert m, f"README.md has no section {title!r}"
    level = len(m.group(1))
    end = re.compile(rf"^#{{1,{level}}} ", re.M).search(text, m.end())
    return text[m.end():end.start() if end else len(text)]


def sh_blocks(text: str) -> list[str]:
    return re.findall(r"```sh\n(.*?)```", text, re.S)


def workbench_lines(text: str) -> list[str]:
    """Every command line of ``text``'s sh blocks that runs ``workbench`` (a line ending
    in a backslash continues on the next)."""
    return [ln.strip() for b in sh_blocks(text) for ln in b.replace("\\\n", " ").splitlines()
            if ln.strip().startswith("workbench ")]


def test_readme_is_short():
    n = len(README.splitlines())
    assert n <= 300, f"README.md has {n} lines; expected at most about 300 (put the rest in docs/)"


def test_the_two_commands_verbatim_and_ci_runs_the_second():
    blocks = [b.strip() for b in sh_blocks(section("The two commands"))]
    assert blocks[:2] == [REPORT_COMMAND, TEST_COMMAND]
    ci = [ln for ln in (ROOT / ".ci" / "run").read_text().splitlines()
          if ln and not ln.startswith("#") and not ln.startswith(("set ", "cd "))]
    assert ci == [TEST_COMMAND], ".ci/run must run the README's test command verbatim"


def test_readme_names_the_docs_build_command():
    assert DOCS_COMMAND in sh_blocks(section("Documentation"))[0]
    assert re.search(r"^docs = \[.*\"mkdocs", (ROOT / "pyproject.toml").read_text(), re.M), \
        "pyproject.toml has no docs extra with mkdocs"


def test_no_commit_ids_and_no_study_history():
    # a commit id is 7-40 hex digits with a digit and a letter; a study's numbers live in
    # docs/trust.md, generated from reports/studies/
    ids = [w for w in re.findall(r"\b[0-9a-f]{7,40}\b", README)
           if re.search(r"\d", w) and re.search(r"[a-f]", w)]
    assert ids == [], f"commit ids in README.md: {ids}"
    for word in ("calibration (", "bisect", "on b1c9c32"):
        assert word not in README


def test_every_command_has_a_row():
    rows = re.findall(r"^\| `workbench ([\w-]+)", section("Commands"), re.M)
    assert set(rows) == set(cli.COMMANDS), \
        f"README command table: missing {sorted(set(cli.COMMANDS) - set(rows))}, " \
        f"unknown {sorted(set(rows) - set(cli.COMMANDS))}"


def test_exit_codes_table_has_every_code_the_cli_returns():
    table = {int(c) for c in re.findall(r"^\| (\d+) \|", section("Exit codes"), re.M)}
    used = {v for k, v in vars(cli).items() if k.startswith("EXIT_") and isinstance(v, int)}
    assert used <= table, f"exit codes {sorted(used - table)} are not in the README's table"
    assert {0, 1, 2, 130, 143} <= table


def test_sections_the_code_cites_exist():
    # workbench/commands/__init__.py and commands/tools.py cite these README sections by name
    for title in ("Exit codes", "Output files"):
        section(title)


@pytest.mark.parametrize("line", workbench_lines(README))
def test_readme_command_lines_parse(line):
    """Every ``workbench ...`` line of the README is a command line the CLI accepts."""
    argv = shlex.split(line)[1:]
    try:
        cli.build_parser().parse_args(cli._join_negative_values(argv))
    except SystemExit as exc:       # argparse's error: an option that does not exist
        pytest.fail(f"{line!r} does not parse (exit {exc.code})")


def test_quick_start_covers_the_loop():
    # the block itself is run by tests/test_quickstart.py
    lines = workbench_lines(section("Quick start: hide an effect, find it again"))
    assert [ln.split()[1] for ln in lines] == ["simulate", "compare", "diagnose", "compare"]
    out = re.search(r"--auto --out (\S+)", lines[2]).group(1)
    assert f"--params {out}/model.toml" in lines[3]


def test_own_run_gives_the_file_format_and_the_loop_on_the_shipped_swing():
    own = section("Your own measured run")
    assert "`t,u,x,alpha`" in own
    lines = workbench_lines(own)
    assert [ln.split()[1] for ln in lines] == ["compare", "diagnose", "compare"]
    out = re.search(r"--auto --out (\S+)", lines[1]).group(1)
    assert f"--params {out}/model.toml" in lines[2]


def test_readme_links_resolve():
    links = re.findall(r"\]\(([^)\s]+)\)", README)
    assert links
    for link in links:
        if re.match(r"[a-z]+://", link):
            continue
        path = link.split("#")[0]
        assert (ROOT / path).exists(), f"README.md links {link}, which does not exist"


def test_readme_file_paths_exist():
    # paths in code spans that name a file of the repository
    for tok in re.findall(r"`([\w./-]+\.(?:py|md|toml|csv|txt))`", README):
        if "/" in tok and not tok.startswith(("reports/", "diag", "site/", "before/", "after/")):
            assert (ROOT / tok).exists(), f"README.md cites {tok}, which does not exist"


@pytest.mark.slow     # about 1 min: compare, diagnose --auto, compare on the shipped 7 s swing
def test_own_run_block_runs_as_written(tmp_path):
    import os
    import subprocess
    import sys

    (tmp_path / "workbench").symlink_to(ROOT / "workbench")   # the paths the README copies
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    block, = sh_blocks(section("Your own measured run"))
    r = subprocess.run(["bash", "-e", "-c", block], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, f"{block}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    verdict = re.search(r"^Verdict: (.*)$", r.stdout, re.M).group(1)
    assert "joint_coulomb" in verdict     # the README says it names dry friction
    assert (tmp_path / "after" / "series.csv").stat().st_size > 0
