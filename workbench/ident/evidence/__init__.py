"""What the data say about a fitted model: fit percent per output
(:mod:`~workbench.ident.evidence.compare`), the residual tests
(:mod:`~workbench.ident.evidence.residuals`), held-out confirmation
(:mod:`~workbench.ident.evidence.confirm`) and the model check of ``workbench compare``
(:mod:`~workbench.ident.evidence.check`).

Imports :mod:`workbench.ident.data` and :mod:`workbench.ident.fitting` only
(``docs/architecture.toml``, ``[subpackages.ident]``).
"""

# the names live in the modules; workbench.ident re-exports the public API
__all__: list[str] = []
