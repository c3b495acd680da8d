# The documentation site (issue 23): `make docs` builds it into site/ with
# warnings as errors; tests/test_docs.py checks that it builds.
site_name: sbmp
site_description: Search-based motion planning for performance driving, on the Equilibrium States Manifold of a drifting car
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - toc.follow
    - content.code.copy

nav:
  - Home: index.md
  - The model and the ESM: model.md
  - Roads and tracks: roads.md
  - Obstacles: obstacles.md
  - The planner: planner.md
  - The OCP and the report: ocp.md
  - Sweeps and fuzzing: sweeps.md
  - Performance: performance.md
  - File formats: formats.md
  - Tests: tests.md
  - API reference: api.md

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - attr_list
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

exclude_docs: |
  griffe_rst.py
  hooks.py

hooks:
  - docs/hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            # The docstrings name several parameters in one entry
            # ("vehicle, surface: ...") and leave types to the signatures.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            extensions:
              - docs/griffe_rst.py
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_if_no_docstring: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: false
