# The documentation site: `pip install ".[docs]" && mkdocs build --strict` (into site/),
# `mkdocs serve` to read it at http://127.0.0.1:8000. Built offline: the theme's fonts are
# the system's (no web fonts), math is MathML made at build time (docs/hooks/mathml.py),
# the figures are generated from the code (docs/hooks/figures.py), search is local.
site_name: dualarm
site_description: Cooperative control of dual-arm robots with online-adapted cooperation
repo_url: null
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: blue grey
      accent: deep orange
hooks:
  - docs/hooks/mathml.py
  - docs/hooks/figures.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/hooks/griffe_roles.py:SphinxRoles
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            members_order: source
            show_if_no_docstring: false
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite
nav:
  - Home: index.md
  - User guide:
      - Install: guide/install.md
      - The task-space API: guide/taskspace.md
      - The robot controller: guide/robot.md
      - Moving tasks: guide/tracking.md
      - Held parts under physics: guide/parts.md
      - Your own task or limit: guide/custom.md
      - Sweeps and Dask: guide/sweeps.md
      - The viewer and the video: guide/viewer-video.md
      - Reliability: guide/reliability.md
      - The study: guide/study.md
      - Benchmarks: guide/benchmarks.md
  - The math: math.md
  - API reference:
      - Overview: reference/index.md
      - Task space: reference/taskspace.md
      - The plant (dualarm.robot): reference/robot.md
      - The controller (dualarm.control): reference/control.md
      - Rendering (dualarm.render): reference/render.md
      - Experiments: reference/experiments.md
      - Sweeps: reference/sweep.md
      - Viewer: reference/viewer.md
      - Compiled core: reference/core.md
      - Support modules: reference/support.md
extra:
  generator: false
