"""A model fitted to a run: the grey-box models (:mod:`~workbench.ident.fitting.model`),
their simulation with forward sensitivities (:mod:`~workbench.ident.fitting.simulate`),
the least-squares problem shared by every fit (:mod:`~workbench.ident.fitting.problem`;
the names, bounds and values of its free quantities in
:mod:`~workbench.ident.fitting.quantities`, its weighted residuals, scores and covariance
in :mod:`~workbench.ident.fitting.criterion`),
independent fits in threads (:mod:`~workbench.ident.fitting.fitpool`), profile-likelihood
intervals (:mod:`~workbench.ident.fitting.profile`) and the model file a command writes
(:mod:`~workbench.ident.fitting.modelfile`).

Imports :mod:`workbench.ident.data` only (``docs/architecture.toml``,
``[subpackages.ident]``).
"""

# the names live in the modules; workbench.ident re-exports the public API
__all__: list[str] = []
