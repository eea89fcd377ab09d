site_name: chainstiff
site_description: When and how a compliant planar serial manipulator buckles
repo_url: ""
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
    - search.highlight
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide: guide.md
  - Theory: theory.md
  - Conventions: conventions.md
  - API overview: api.md
  - API reference: reference.md
  - Command line: cli.md
  - Gallery: gallery.md
  - Performance: performance.md
  - Accuracy: accuracy.md
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            members_order: source
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
hooks:
  - docs/hooks/generated.py
exclude_docs: |
  hooks/
