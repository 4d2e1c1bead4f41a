"""The README's equation table: every transcribed equation has a row; every cited file and
name exists."""

from __future__ import annotations

import re
from pathlib import Path

from workbench.verify.printed import PRINTED_TEXT

ROOT = Path(__file__).resolve().parents[1]


def equation_rows() -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    m = re.search(r"\| eq\. \| derived or declared \|[^\n]*\n\|[- |]+\n((?:\|[^\n]*\n)+)", text)
    assert m, "README.md has no equation table (| eq. | derived or declared | ...)"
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
