"""The import contract: no cycle, no upward import, no function-level import of cheap code.

The contract is data: ``docs/architecture.toml`` (which package may import which, the leaf
and command modules, the heavy dependencies), read here and shown by the docs
(``docs/architecture.md``), so the documentation and the imports cannot drift apart.
"""

from __future__ import annotations

import ast
import importlib
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "workbench"
CONTRACT = ROOT / "docs" / "architecture.toml"


def contract() -> dict:
    """``docs/architecture.toml``: the import contract as data."""
    with CONTRACT.open("rb") as f:
        return tomllib.load(f)


_C = contract()
# below every package: leaf modules any layer may import
BASE = {"workbench"} | {f"workbench.{m}" for m in _C["leaf"]}
# above every package: the command layer (the package workbench.commands, __main__)
COMMAND = {f"workbench.{m}" for m in _C["command"]}
# third-party packages imported inside functions because they are heavy or optional
HEAVY = set(_C["heavy"])
# workbench modules that exist to carry a heavy dependency, imported lazily
CARRIERS = {f"workbench.{m}" for m in _C["carriers"]}
# the figure modules a result's plot() imports when called (from its own package)
PLOTS = {f"workbench.{m}" for m in _C["plots"]}


def modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = modules()


def is_command(mod: str) -> bool:
    return mod in COMMAND or any(mod.startswith(f"{c}.") for c in COMMAND)


def package(mod: str) -> str:
    """``workbench.sim.loop`` -> ``sim``; base and command modules -> their own name."""
    if mod in BASE or is_command(mod):
        return mod
    return mod.split(".")[1]


def subpackage(mod: str) -> str | None:
    """``workbench.ident.data.size`` -> ``data``: the sub-package of a package the contract
    splits (``[subpackages.<package>]``); None for a module directly in the package
    (``workbench.ident.plots``, ``workbench.ident``) and for other packages."""
    pkg = package(mod)
    return _sub(mod, pkg) if pkg in contract_sublayers() else None


def imports(path: Path, known=MODULES):
    """(target, line, function-level?) for every import of ``path``; workbench targets
    resolved to the module named (``from a import b``: ``a.b`` when that is a module)."""
    tree = ast.parse(path.read_text())
    top = {id(n) for n in tree.body}
    for node in tree.body:          # imports under a top-level if/try are module-level too
        if isinstance(node, (ast.If, ast.Try)):
            top |= {id(n) for n in ast.walk(node)}
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            targets = [a.name for a in n.names]
        elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
            if n.module == "__future__":
                continue
            targets = [f"{n.module}.{a.name}" if f"{n.module}.{a.name}" in known else n.module
                       for a in n.names]
        else:
            continue
        for t in dict.fromkeys(targets):
            yield t, n.lineno, id(n) not in top


def plot_call(m: str, t: str, local: bool) -> bool:
    """Whether ``m`` imports ``t`` as a result's ``plot()`` does: inside a function, a
    figure module of its own package (no edge of the import graph: it runs when called)."""
    return local and t in PLOTS and package(t) == package(m)


def graph(known=MODULES) -> dict[str, set[str]]:
    g = {m: set() for m in known}
    for m, p in known.items():
        for t, _, local in imports(p, known):
            if plot_call(m, t, local):
                continue
            if t.split(".")[0] == "workbench" and t != m:
                while t not in known:
                    t = t.rpartition(".")[0]
                if t != m:
                    g[m].add(t)
    return g


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def contract_layers() -> dict[str, set[str]]:
    """``[packages]`` of ``docs/architecture.toml``: each package and what it may import."""
    return {name: set(deps) for name, deps in _C["packages"].items()}


def contract_sublayers() -> dict[str, dict[str, set[str]]]:
    """``[subpackages.<package>]`` of ``docs/architecture.toml``: each sub-package of a
    package and the sub-packages it may import."""
    return {pkg: {sub: set(deps) for sub, deps in subs.items()}
            for pkg, subs in _C.get("subpackages", {}).items()}


def upward(g: dict[str, set[str]], layers: dict[str, set[str]],
           sublayers: dict[str, dict[str, set[str]]] | None = None) -> list[str]:
    sublayers = contract_sublayers() if sublayers is None else sublayers
    bad = []
    for m, deps in sorted(g.items()):
        for d in sorted(deps):
            if d in BASE:
                continue
            if is_command(d) and not is_command(m):
                bad.append(f"{m} imports the command layer ({d})")
                continue
            if is_command(m) or m in BASE and d in BASE:
                continue
            if m in BASE:
                bad.append(f"{m} (a leaf) imports {d}")
                continue
            pm, pd = package(m), package(d)
            if pm != pd and pd not in layers.get(pm, set()):
                bad.append(f"{m} imports {d}: {pm} may import {sorted(layers.get(pm, ()))}")
            if pm == pd and pm in sublayers:
                sm, sd = _sub(m, pm), _sub(d, pm)
                if sm is None or sm == sd:
                    continue
                if sd is None:
                    bad.append(f"{m} imports {d}, which sits above the sub-packages of {pm}")
                elif sd not in sublayers[pm].get(sm, set()):
                    bad.append(f"{m} imports {d}: {pm}.{sm} may import "
                               f"{sorted(sublayers[pm].get(sm, ()))}")
    return bad


def _sub(mod: str, pkg: str) -> str | None:
    """The sub-package of ``mod`` within ``pkg`` (None: directly in the package)."""
    parts = mod.split(".")
    return parts[2] if len(parts) > 3 and parts[1] == pkg else None


def test_no_import_cycle():
    assert cycles(graph()) == []


def test_no_cycle_between_packages():
    pkgs: dict[str, set[str]] = {}
    for m, deps in graph().items():
        if m in BASE or is_command(m):
            continue
        pkgs.setdefault(package(m), set()).update(
            package(d) for d in deps if d not in BASE and not is_command(d))
    assert cycles({k: v - {k} for k, v in pkgs.items()}) == []


def test_no_cycle_between_subpackages():
    subs: dict[str, set[str]] = {}
    for m, deps in graph().items():
        if subpackage(m) is not None:
            subs.setdefault(f"{package(m)}.{subpackage(m)}", set()).update(
                f"{package(d)}.{subpackage(d)}" for d in deps
                if d not in BASE and not is_command(d) and package(d) == package(m)
                and subpackage(d) is not None)
    assert cycles({k: v - {k} for k, v in subs.items()}) == []


def test_contract_names_the_subpackages_that_exist_and_they_flow_one_way():
    for pkg, subs in contract_sublayers().items():
        assert pkg in contract_layers(), f"[subpackages.{pkg}]: {pkg} is no package"
        found = {subpackage(m) for m in MODULES if package(m) == pkg} - {None}
        assert found == set(subs), f"[subpackages.{pkg}] names {sorted(subs)}; " \
            f"workbench/{pkg}/ has {sorted(found)}"
        unknown = {d for deps in subs.values() for d in deps} - set(subs)
        assert unknown == set(), f"[subpackages.{pkg}]: {sorted(unknown)} are no sub-packages"
        assert cycles(subs) == [], f"[subpackages.{pkg}] allows an import cycle"


def test_contract_names_what_exists_and_flows_one_way():
    layers = contract_layers()
    for m in BASE | COMMAND | CARRIERS | PLOTS:
        assert m in MODULES, f"docs/architecture.toml names {m}, which is no module"
    unknown = {d for deps in layers.values() for d in deps} - set(layers)
    assert unknown == set(), f"docs/architecture.toml: {sorted(unknown)} are no packages"
    assert cycles(layers) == [], "docs/architecture.toml allows an import cycle"


def test_no_upward_import():
    layers = contract_layers()
    assert set(layers) == {package(m) for m in MODULES if m not in BASE and not is_command(m)}
    assert upward(graph(), layers) == []


def test_function_level_imports_only_for_heavy_dependencies():
    bad = []
    for m, p in MODULES.items():
        for t, line, local in imports(p):
            if not local or t.split(".")[0] in HEAVY or t in CARRIERS or plot_call(m, t, local):
                continue
            # a command module commands.<package> imports that package's code (or the
            # studies it runs) when the command runs: `workbench --help` stays fast
            if (is_command(m) and t.startswith("workbench.") and t not in BASE
                    and not is_command(t)
                    and package(t) in (m.rpartition(".")[2], "studies")):
                continue
            bad.append(f"{p.relative_to(ROOT)}:{line} imports {t} inside a function")
    assert bad == []


def test_commands_live_in_the_command_layer_named_after_their_package():
    # no package keeps a cli module of its own; commands.<name> is a package's commands
    # or one of the layer's helpers
    layers = contract_layers()
    assert [m for m in MODULES if m.endswith(".cli") or m == "workbench.cli"] == []
    own = {m.rpartition(".")[2] for m in MODULES if m.startswith("workbench.commands.")}
    assert own - set(layers) == {"tools", "options", "forked"}


@pytest.mark.parametrize("edges, expected", [
    ({"a": {"b"}, "b": {"a"}}, [["a", "b"]]),
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c"]]),
    ({"a": {"b"}, "b": set()}, []),
])
def test_cycle_finder_finds_cycles(edges, expected):
    assert cycles(edges) == expected


def test_upward_imports_are_found():
    layers = {"model": set(), "design": {"model"}, "sim": {"model", "design"}}
    g = {"workbench.model.params": {"workbench.design.derive", "workbench.errors"},
         "workbench.design.derive": {"workbench.model.params"},
         "workbench.sim.sweep": {"workbench.commands.tools", "workbench.model.params"},
         "workbench.commands.sim": {"workbench.commands.tools", "workbench.sim.sweep"}}
    assert upward(g, layers) == [
        "workbench.model.params imports workbench.design.derive: model may import []",
        "workbench.sim.sweep imports the command layer (workbench.commands.tools)"]


def test_upward_imports_between_subpackages_are_found():
    layers = {"ident": set()}
    sub = {"ident": {"data": set(), "fitting": {"data"}}}
    g = {"workbench.ident.data.size": {"workbench.ident.fitting.problem"},
         "workbench.ident.fitting.problem": {"workbench.ident.data.size",
                                             "workbench.ident.plots"},
         "workbench.ident.plots": {"workbench.ident.fitting.problem"}}
    assert upward(g, layers, sub) == [
        "workbench.ident.data.size imports workbench.ident.fitting.problem: "
        "ident.data may import []",
        "workbench.ident.fitting.problem imports workbench.ident.plots, which sits above "
        "the sub-packages of ident"]


# modules without __all__ yet (files other sessions edit); a test fails when one gets it
NO_ALL_TOLERATED: set[str] = set()


def test_every_module_declares_its_public_names():
    missing, unknown = [], []
    for m in MODULES:
        if is_command(m) or m in ("workbench.report", "workbench.verify"):   # no API of their own
            continue
        mod = importlib.import_module(m)
        names = getattr(mod, "__all__", None)
        if names is None:
            missing.append(m)
            continue
        unknown += [f"{m}.{n}" for n in names if not hasattr(mod, n)]
    assert unknown == []
    assert sorted(missing) == sorted(NO_ALL_TOLERATED)
