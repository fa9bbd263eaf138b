site_name: jaxpen
site_description: Penetration depth of (spinning) spheres into granular beds, predicted and fitted with JAX
docs_dir: docs

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - search.suggest
    - search.highlight
    - content.code.copy
  palette:
    - media: "(prefers-color-scheme: light)"
      scheme: default
      toggle:
        icon: material/brightness-7
        name: Switch to dark mode
    - media: "(prefers-color-scheme: dark)"
      scheme: slate
      toggle:
        icon: material/brightness-4
        name: Switch to light mode

markdown_extensions:
  - admonition
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - toc:
      permalink: true
  - tables

extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            # each public name under a heading of its own, with its signature, as in
            # diffrax's reference
            show_root_heading: true
            show_root_full_path: true
            show_signature: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            members_order: source
            merge_init_into_class: true
            heading_level: 3

nav:
  - Home: index.md
  - User guide:
      - Getting started: getting-started.md
      - Data format: data.md
      - Fitting: fitting.md
      - The posterior: posterior.md
      - Comparison, design and planning: studies.md
  - Background:
      - The model: physics.md
  - Internals:
      - Performance: performance.md
      - Architecture: architecture.md
  - Reference:
      - Command line: cli.md
      - API reference: api.md
      - Changelog: changelog.md
