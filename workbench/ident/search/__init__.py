"""The search for what a model is missing: the ranking of the candidate effects
(:mod:`~workbench.ident.search.ranking`), adding them and refitting
(:mod:`~workbench.ident.search.refit`), the stretches of a run no model explains
(:mod:`~workbench.ident.search.stretch`) and the whole loop
(:mod:`~workbench.ident.search.diagnose`).

The highest of the identification's sub-packages: it may import the other three
(``docs/architecture.toml``, ``[subpackages.ident]``); only :mod:`workbench.ident` and
:mod:`workbench.ident.plots` sit above it.
"""

# the names live in the modules; workbench.ident re-exports the public API
__all__: list[str] = []
