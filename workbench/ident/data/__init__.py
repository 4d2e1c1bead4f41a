"""The measured run: loading and checking it (:mod:`~workbench.ident.data.measurements`),
its channels' noise level and resolution (:mod:`~workbench.ident.data.noise`), the size
guard that fits a long run to the memory budget (:mod:`~workbench.ident.data.size`), the
signal-processing steps the residual tests share (:mod:`~workbench.ident.data.filters`)
and the time series the commands write (:mod:`~workbench.ident.data.export`).

The lowest of the identification's sub-packages: it imports none of the others
(``docs/architecture.toml``, ``[subpackages.ident]``).
"""

# the names live in the modules; workbench.ident re-exports the public API
__all__: list[str] = []
