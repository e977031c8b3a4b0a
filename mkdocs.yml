# The documentation site: `make docs` serves it, `make docs-build` builds it with warnings as
# errors (CI runs that). Nothing here fetches from the network at build time.
site_name: sagin
site_description: >-
  Secure downlink to a UAV swarm with movable antennas in a space-air-ground network:
  simulator, channel knowledge map and MAPPO on Stable-Baselines3
docs_dir: docs
site_dir: site
strict: true
# The griffe extension of the API reference (below), not a page.
exclude_docs: |
  hooks/
# Links from a page to committed data outside docs/ (../results/...) name the repository path
# on the site instead of linking nowhere.
hooks:
  - docs/hooks/repo_links.py

theme:
  name: material
  # No Google Fonts: the site reads the same offline.
  font: false
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: light mode

nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Guide:
      - The environment: environment.md
      - Training: training.md
      - Experiments: experiments.md
      - Extending: extending.md
      - Any PettingZoo env: pettingzoo.md
      - Loading files safely: trust.md
  - Reference documents:
      - The headline in detail: headline.md
      - Model (every decision): MODEL.md
      - Results: RESULTS.md
      - Performance: PERFORMANCE.md
      - Status: status.md
  - API reference:
      - reference/index.md
      - Configuration: reference/config.md
      - Physics (sagin.phy): reference/phy.md
      - Channel knowledge map (sagin.ckm): reference/ckm.md
      - Environment (sagin.env): reference/env.md
      - Baselines (sagin.baselines): reference/baselines.md
      - Experiments (sagin.experiments): reference/experiments.md
      - Learning (policies): reference/policies.md
      - Variants, plugins, evaluation: reference/misc.md
  - Changelog: changelog.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: info
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences
  - pymdownx.snippets:
      # Pages include tested files (examples/, CHANGELOG.md) instead of copies; a missing
      # file fails the build. An include sits in a ``` { .python } fence, which ruff's
      # Markdown formatting (ruff format --check .) leaves alone.
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            # The project's docstrings are reST: roles and simple tables are rewritten by
            # docs/hooks/rst_docstrings.py; a few use NumPy sections (sagin.phy.ephemeris).
            extensions:
              - docs/hooks/rst_docstrings.py:RstDocstrings
            docstring_style: auto
            docstring_options:
              style_order: [sphinx, numpy]
              default: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            filters: ["!^_"]
            heading_level: 2
