"""The status vocabularies (workbench/status.py): members are their words, and the
package compares and assigns members, not bare strings."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from workbench.status import (
    CertificateStatus, LimitedBy, RankingStatus, RunStatus, StageStatus, Verdict,
)

PKG = Path(__file__).resolve().parents[1] / "workbench"
ENUMS = (Verdict, CertificateStatus, LimitedBy, StageStatus, RunStatus, RankingStatus)


@pytest.mark.parametrize("enum", ENUMS)
def test_members_are_their_words(enum):
    for m in enum:
        assert m == m.value and f"{m}" == m.value and str(m) == m.value
        assert json.dumps({m: m}) == f'{{"{m.value}": "{m.value}"}}'
        back = json.loads(json.dumps(m))
        assert type(back) is str and enum(back) is m


def test_verdict_of_and_unknown_words():
    assert Verdict.of(True) is Verdict.HOLDS and Verdict.of(False) is Verdict.FAILS
    with pytest.raises(ValueError, match="'proven' is not a valid CertificateStatus"):
        CertificateStatus("proven")


def _bare_words(path: Path, words: set[str]) -> list[str]:
    tree = ast.parse(path.read_text())
    docs = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr)
            and isinstance(n.value, ast.Constant)}
    return [f"{path.relative_to(PKG.parent)}:{n.lineno} {n.value!r}" for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and n.value in words and id(n) not in docs]


def test_no_bare_status_words_in_the_package():
    # "failed" is a run status too (and a key): the run-status scan below covers it
    words = {m.value for e in (Verdict, CertificateStatus, RankingStatus) for m in e} - {"failed"}
    bad = [b for p in sorted(PKG.rglob("*.py")) if p.name != "status.py"
           for b in _bare_words(p, words)]
    assert bad == []


def test_the_scan_finds_a_bare_word():
    f = PKG / "status.py"      # the one module that spells the words
    assert len(_bare_words(f, {"holds", "certified"})) == 2


#: Run statuses no other word of the package spells; "ok", "failed" and "skipped" are
#: also keys, column names and stage kinds, so those count only where a status is meant.
RUN_ONLY = {RunStatus.NO_HANDOVER.value, RunStatus.DIVERGED.value, RunStatus.TASK_FAILED.value}


def _words_in(node, words: set[str]) -> list[ast.Constant]:
    return [n for n in ast.walk(node) if isinstance(n, ast.Constant) and n.value in words]


def _run_status_words(source: str, where: str = "") -> list[str]:
    """A run status spelled out where a status is compared, assigned (to a name, key or
    keyword with "status" in it) or set; the distinctive words anywhere but docstrings."""
    tree = ast.parse(source)
    words = {m.value for m in RunStatus}
    hits = [c for c in _words_in(tree, RUN_ONLY)]
    for n in ast.walk(tree):
        if isinstance(n, ast.Compare):
            hits += [c for c in [n.left, *n.comparators]
                     if isinstance(c, ast.Constant) and c.value in words]
        elif isinstance(n, (ast.Assign, ast.AnnAssign)) and n.value is not None:
            targets = n.targets if isinstance(n, ast.Assign) else [n.target]
            if any("status" in ast.unparse(t).lower() for t in targets):
                hits += _words_in(n.value, words)
        elif isinstance(n, ast.keyword) and n.arg and "status" in n.arg:
            hits += _words_in(n.value, words)
        elif isinstance(n, ast.Dict):
            hits += [c for k, v in zip(n.keys, n.values) if isinstance(k, ast.Constant)
                     and "status" in str(k.value) for c in _words_in(v, words)]
    docs = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Expr)
            and isinstance(n.value, ast.Constant)}
    return sorted({f"{where}:{c.lineno} {c.value!r}" for c in hits if id(c) not in docs})


def test_no_bare_run_status_words_in_the_package():
    bad = [b for p in sorted(PKG.rglob("*.py")) if p.name != "status.py"
           for b in _run_status_words(p.read_text(), str(p.relative_to(PKG.parent)))]
    assert bad == []


def test_the_run_status_scan_finds_each_way_of_spelling_a_status():
    src = ("if r.status == 'ok': pass\n"
           "row['tracking_status'] = 'ok' if k is None else 'diverged'\n"
           "x = Outcome(status='skipped')\n"
           "d = {'swingup_status': 'failed', 'ok': 1}\n"
           "status: str = 'ok'\n"
           "y = 'no_handover'\n")
    assert [h.split()[0] for h in _run_status_words(src)] == [
        ":1", ":2", ":2", ":3", ":4", ":5", ":6"]
    assert _run_status_words("row = {'ok': 'ok'}\nkind = 'skipped'\n") == []
