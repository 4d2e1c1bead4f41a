"""mkdocs hooks: the generated parts of the documentation.

- ``<!-- studies: KIND -->`` in a page: the tables of the committed studies of that kind
  (``docs/gen_trust.py``, from ``reports/studies/*.json``).
- ``<!-- generated: architecture -->``: the import contract, from ``docs/architecture.toml``
  (the file ``tests/test_architecture.py`` enforces).
- ``<!-- generated: effects -->``: the effect library, from the registry in
  ``workbench/model/effects.py``.
- ``reference/<package>.md``: one API-reference page per package, listing its modules for
  mkdocstrings (numpydoc docstrings), made from the files of the package, so a new module
  is documented without editing a page.

Used by ``mkdocs build`` (``hooks:`` in ``mkdocs.yml``); the functions are plain Python, so
the tests call them without mkdocs.
"""

from __future__ import annotations

import importlib.util
import re
import tomllib
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
PKG = ROOT / "workbench"
MARKER = re.compile(r"<!--\s*(studies|generated):\s*([\w-]+)\s*-->")


def _gen_trust():
    spec = importlib.util.spec_from_file_location("gen_trust", DOCS / "gen_trust.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def contract() -> dict:
    with (DOCS / "architecture.toml").open("rb") as f:
        return tomllib.load(f)


def architecture_md() -> str:
    """The import contract as Markdown tables."""
    c = contract()

    def names(xs):
        return ", ".join(f"`{x}`" for x in xs) or "nothing"

    leaf = names(c["leaf"])
    out = [f"| package | may import (besides the leaf modules {leaf}) |", "| --- | --- |"]
    out += [f"| `{p}` | {names(deps)} |" for p, deps in c["packages"].items()]
    for pkg, subs in c.get("subpackages", {}).items():
        out += ["", f"| sub-package of `{pkg}` | may import (besides what `{pkg}` may) |",
                "| --- | --- |"]
        out += [f"| `{pkg}.{s}` | {names(f'{pkg}.{d}' for d in deps)} |"
                for s, deps in subs.items()]
        out += [f"| the modules directly in `{pkg}/` | every sub-package of `{pkg}` (none "
                f"imports them) |"]
    out += ["", "| rule | modules |", "| --- | --- |",
            f"| leaf modules, below every package (import no package) | {leaf} |",
            f"| command layer, above every package (no package imports it) | "
            f"{names(c['command'])} (`commands.<package>` may import that package inside "
            f"a function) |",
            f"| heavy dependencies a function may import lazily | {names(c['heavy'])} |",
            f"| modules imported lazily because they carry a heavy dependency | "
            f"{names(c['carriers'])} |",
            f"| figure modules a result's `plot()` imports when called (own package) | "
            f"{names(c['plots'])} |"]
    return "\n".join(out) + "\n"


def effects_md() -> str:
    """The effect library as a Markdown table (imports the workbench)."""
    from workbench.model.effects import DEFAULT_LIBRARY

    out = ["| effect | entry point | what it models | parameters (default, unit) |",
           "| --- | --- | --- | --- |"]
    for n in DEFAULT_LIBRARY.names():
        e = DEFAULT_LIBRARY.get(n)
        ps = "; ".join(f"`{p.name}` = {p.default:g} {p.unit}: {p.meaning}" for p in e.params)
        note = "" if e.identifiable else " (not identifiable from a log)"
        out.append(f"| `{n}` | {e.entry.replace('_', ' ')} | {e.meaning}{note} | {ps} |")
    return "\n".join(out).replace("\\", "\\\\") + "\n"


def fill(markdown: str) -> str:
    """A page's Markdown with every marker replaced by what it stands for.

    Raises
    ------
    ValueError
        An unknown marker (the build fails rather than print a page with a hole).
    """
    gen = {"architecture": architecture_md, "effects": effects_md}

    def one(m):
        what, name = m.group(1), m.group(2)
        if what == "studies":
            return _gen_trust().render(name)
        if name not in gen:
            raise ValueError(f"<!-- generated: {name} -->: expected one of {sorted(gen)}")
        return gen[name]()

    return MARKER.sub(one, markdown)


def reference_pages() -> dict[str, str]:
    """``reference/<package>.md`` -> its Markdown: every module of the package, in order."""
    c = contract()
    pages = {}
    leaf = [f"workbench.{m}" for m in c["leaf"]]
    pages["reference/base.md"] = _ref_page(
        "Leaf modules", "Below every package: errors, files, plotting, status vocabularies, "
        "input checks and provenance.", leaf)
    for pkg in c["packages"]:
        path = PKG / pkg
        if path.is_dir():
            mods = [f"workbench.{pkg}"]
            # its sub-packages in the order data flows (docs/architecture.toml), each
            # with its modules, then the modules directly in the package
            for sub in c.get("subpackages", {}).get(pkg, {}):
                mods += [f"workbench.{pkg}.{sub}"] + [
                    f"workbench.{pkg}.{sub}.{p.stem}" for p in sorted((path / sub).glob("*.py"))
                    if p.stem != "__init__"]
            mods += [f"workbench.{pkg}.{p.stem}" for p in sorted(path.glob("*.py"))
                     if p.stem != "__init__"]
        else:
            mods = [f"workbench.{pkg}"]
        pages[f"reference/{pkg}.md"] = _ref_page(f"`workbench.{pkg}`", "", mods)
    return pages


def _ref_page(title: str, intro: str, modules: list[str]) -> str:
    out = [f"# {title}", ""] + ([intro, ""] if intro else [])
    for m in modules:
        out += [f"::: {m}", ""]
        if (PKG / m.removeprefix("workbench.").replace(".", "/") / "__init__.py").is_file():
            # a package: its docstring only, its names are documented in their modules
            out[-1:] = ["    options:", "      members: false", ""]
    return "\n".join(out)


#: Sphinx roles of the numpydoc docstrings (``:func:`name` ``), which mkdocstrings leaves
#: as text, and the reST literal-block marker ``::`` at the end of a paragraph
ROLE = re.compile(r":(?:py:)?(?:func|meth|attr|data|mod|class|obj|exc|const|ref|doc|term):"
                  r"(?=<code>)")
LITERAL = re.compile(r"::</p>")


def clean_html(html: str) -> str:
    """A rendered page without the docstrings' Sphinx role prefixes and ``::`` markers."""
    return LITERAL.sub(":</p>", ROLE.sub("", html))


def nav_pages(nav) -> list[str]:
    """Every page a nav (mkdocs.yml's ``nav``: lists of strings and one-key dicts) names."""
    if isinstance(nav, str):
        return [nav]
    if isinstance(nav, dict):
        return [p for v in nav.values() for p in nav_pages(v)]
    return [p for item in nav or [] for p in nav_pages(item)]


def unlisted(nav) -> dict[str, str]:
    """Pages in docs/ the nav does not name, by file name, with their titles (their first
    ``# `` heading): the build lists them under "More", so a page another engineer adds
    is on the site before anyone edits mkdocs.yml."""
    listed = set(nav_pages(nav))
    out = {}
    for p in sorted(DOCS.rglob("*.md")):
        rel = str(p.relative_to(DOCS))
        if rel not in listed:
            m = re.search(r"^# (.+)$", p.read_text(), re.M)
            out[rel] = m.group(1).replace("`", "").strip() if m else p.stem
    return out


# ---- mkdocs events -------------------------------------------------------------------

def on_config(config):
    extra = unlisted(config["nav"])
    if extra and config["nav"] is not None:
        config["nav"].append({"More": [{t: p} for p, t in extra.items()]})
    return config


def on_files(files, config):
    from mkdocs.structure.files import File

    for uri, text in reference_pages().items():
        files.append(File.generated(config, uri, content=text))
    return files


def on_page_markdown(markdown, page, config, files):
    return fill(markdown)


def on_page_content(html, page, config, files):
    return clean_html(html)
