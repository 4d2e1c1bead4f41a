"""Where a result came from: the git commit of the workbench that computed it.

Reports and calibration studies record it, so a number can be traced to the code that
made it (and a study assembled from several runs says which code made which runs).
"""
from __future__ import annotations

import subprocess
from pathlib import Path

__all__ = ["git_commit"]


def git_commit(dirty: bool = False) -> str:
    """The short commit hash of the workbench's checkout.

    Parameters
    ----------
    dirty : bool
        Append ``"+dirty"`` when tracked files differ from that commit (the result then
        came from code no commit holds).

    Returns
    -------
    str
        For example ``"cbdcd81"`` or ``"cbdcd81+dirty"``; ``"unknown"`` outside a git
        checkout (an installed wheel) or without git.
    """
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5, cwd=here)
        sha = out.stdout.strip()
        if out.returncode != 0 or not sha:
            return "unknown"
        if dirty:
            st = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10, cwd=here)
            if st.returncode == 0 and st.stdout.strip():
                sha += "+dirty"
        return sha
    except (OSError, subprocess.SubprocessError):
        return "unknown"
