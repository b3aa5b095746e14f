# The handbook: `make docs` builds it into site/; `make lint` builds it strict (a broken link, a missing page or an
# API docstring mkdocstrings cannot read fails CI).
site_name: segfly
site_description: Reproducible aerial RGB and RGB-thermal semantic-segmentation datasets by the 2D-3D-2D paradigm
repo_name: segfly
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null  # prose docstrings: rendered as they are written
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_signature_annotations: true
            separate_signature: true

validation:
  nav:
    omitted_files: info
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

not_in_nav: |
  /decisions/0*.md

nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Method: method.md
  - Real surveys: real-surveys.md
  - Input format and conventions: formats.md
  - The dataset: dataset.md
  - Running at scale: running.md
  - Firefly: firefly.md
  - Performance: performance.md
  - Development: development.md
  - Decision records: decisions/index.md
  - API reference:
      - base: api/base.md
      - geometry: api/geometry.md
      - inputs: api/inputs.md
      - recon (step 1): api/recon.md
      - labels (step 2): api/labels.md
      - render (step 3): api/render.md
      - register (step 4): api/register.md
      - dataset: api/dataset.md
      - evaluate: api/evaluate.md
      - synth: api/synth.md
      - firefly: api/firefly.md
      - project: api/project.md
      - bench: api/bench.md
