"""The forked call behind ``workbench compare --out``'s figures (workbench.commands.forked)."""

from __future__ import annotations

import os

import pytest

from workbench.commands.forked import ForkedCall, ForkedCallError
from workbench.errors import OptionError

FORKS = hasattr(os, "fork")


def _fail(x):
    raise ValueError(f"bad {x}")


@pytest.mark.skipif(not FORKS, reason="no os.fork on this platform")
def test_the_call_runs_in_a_child_that_is_always_reaped():
    with ForkedCall("json") as fc:
        assert fc.pid is not None
        fc.submit(os.getpid)
        child = fc.result()
    assert child != os.getpid()
    with pytest.raises(ChildProcessError):
        os.waitpid(child, os.WNOHANG)
    with ForkedCall("json") as fc:
        fc.submit(_fail, 3)
        with pytest.raises(ForkedCallError, match="in the child process: ValueError: bad 3"):
            fc.result()
    with ForkedCall("json") as fc:   # never submitted (the command failed first)
        pid = fc.pid
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)


def test_without_forking_the_call_runs_here(monkeypatch):
    monkeypatch.setenv("WORKBENCH_FORK", "0")
    with ForkedCall("json") as fc:
        assert fc.pid is None
        fc.submit(os.getpid)
        assert fc.result() == os.getpid()
    monkeypatch.setenv("WORKBENCH_FORK", "yes")
    with pytest.raises(OptionError, match="WORKBENCH_FORK = 'yes'; expected 0 or 1"):
        ForkedCall("json")
