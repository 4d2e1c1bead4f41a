"""The notebooks in notebooks/ (jupytext percent scripts) execute without error."""

from __future__ import annotations

from pathlib import Path

import pytest

NB_DIR = Path(__file__).resolve().parents[1] / "notebooks"


def execute(path: Path, timeout: int = 600):
    import jupytext
    from nbclient import NotebookClient

    nb = jupytext.read(path)
    NotebookClient(nb, timeout=timeout, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    return nb


FREE_SWING = NB_DIR.parents[1] / "shared" / "data" / "multiarm-single-freeswing"


@pytest.mark.parametrize("name", ["design_review.py", "hidden_effect.py", "free_swing.py"])
def test_notebook_executes(name):
    if name == "free_swing.py" and not FREE_SWING.is_dir():
        pytest.skip(f"the real free swing is not present at {FREE_SWING}")
    nb = execute(NB_DIR / name)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
