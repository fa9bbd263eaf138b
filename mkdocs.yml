site_name: jaxpen
site_description: Penetration depth of (spinning) spheres into granular beds, predicted and fitted with JAX
docs_dir: docs
# the hook that makes a page of each notebook (docs/tutorial.ipynb), not a page itself
exclude_docs: |
  _hooks/
hooks:
  - docs/_hooks/notebooks.py

theme:
  name: material
  font: false  # the system's fonts: no request to Google Fonts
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

# MathJax 3.2.2 (Apache-2.0, docs/javascripts/vendor/mathjax/LICENSE) ships with the
# site: its SVG output with every TeX extension in one file, no fonts or parts fetched
extra_css:
  - stylesheets/notebook.css

extra_javascript:
  - javascripts/mathjax.js
  - javascripts/vendor/mathjax/tex-svg-full.js

# iframe-worker 1.0.4 (MIT, docs/javascripts/vendor/iframe-worker/LICENSE): the offline
# plugin's worker shim for search from disk, shipped rather than fetched from a CDN
extra:
  polyfills:
    - javascripts/vendor/iframe-worker/shim.js

plugins:
  - search
  # search from the file system too (its index in a script), and page links to
  # .html files, not folders: the site works opened from disk
  - offline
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
      - "Tutorial (notebook)": tutorial.md
      - Data format: data.md
      - Fitting: fitting.md
      - The posterior: posterior.md
      - Comparison, design and planning: studies.md
      - "DEM drops (LAMMPS)": dem.md
  - Background:
      - The model: physics.md
  - Internals:
      - Performance: performance.md
      - Architecture: architecture.md
  - Reference:
      - Command line: cli.md
      - API reference: api.md
      - Changelog: changelog.md
