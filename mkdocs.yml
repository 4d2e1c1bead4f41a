# The documentation site: `python -m pip install -q -e '.[docs]' && mkdocs build --strict`
# (README, "Documentation"). docs/hooks.py fills in the generated parts: the tables of
# trust.md from reports/studies/*.json, the import contract from docs/architecture.toml,
# the effect library, and one API-reference page per package.
site_name: Pendulum control-design workbench
site_description: Derive, verify, certify, simulate and validate the controller and observer of an inverted pendulum on a carriage, and check a model against measurements.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  *.py
  *.toml
hooks:
  - docs/hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - toc:
      permalink: true
  - tables
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: numpy
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_source: false
            show_if_no_docstring: false
            filters: ["!^_"]
nav:
  - Home: index.md
  - User guide:
      - Quick start: quickstart.md
      - Commands: commands.md
      - Parameter files: parameters.md
      - Limits and ranges: limits.md
      - Hardening: hardening.md
      - Python API: python-api.md
      - The design-review report: report.md
      - Monte Carlo: montecarlo.md
  - Model versus measurement:
      - How diagnose decides: diagnose.md
      - How far to trust diagnose: trust.md
  - The design:
      - What the workbench finds: findings.md
  - Development:
      - Architecture: architecture.md
      - Tests, analyses, benchmarks: testing.md
  - API reference:
      - Leaf modules: reference/base.md
      - model: reference/model.md
      - parallel: reference/parallel.md
      - design: reference/design.md
      - verify: reference/verify.md
      - certify: reference/certify.md
      - gp: reference/gp.md
      - sim: reference/sim.md
      - ident: reference/ident.md
      - robust: reference/robust.md
      - studies: reference/studies.md
      - report: reference/report.md
