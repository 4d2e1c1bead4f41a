"""The status vocabularies (workbench/status.py): members are their words, and the
package compares and assigns members, not bare strings."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from workbench.status import CertificateStatus, LimitedBy, StageStatus, Verdict

PKG = Path(__file__).resolve().parents[1] / "workbench"
ENUMS = (Verdict, CertificateStatus, LimitedBy, StageStatus)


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
    words = {m.value for e in (Verdict, CertificateStatus) for m in e}
    bad = [b for p in sorted(PKG.rglob("*.py")) if p.name != "status.py"
           for b in _bare_words(p, words)]
    assert bad == []


def test_the_scan_finds_a_bare_word():
    f = PKG / "status.py"      # the one module that spells the words
    assert len(_bare_words(f, {"holds", "certified"})) == 2
