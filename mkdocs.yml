site_name: vibench
site_description: Benchmark and verification suite for discretizations of flexible tubes conveying fluid
docs_dir: docs
site_dir: site
strict: true
theme:
  name: readthedocs
  navigation_depth: 3
nav:
  - Home: index.md
  - Physics: physics.md
  - Schemes: schemes.md
  - Metrics: metrics.md
  - Studies: studies.md
  - Results: results.md
  - Comparing runs: compare.md
  - Extending: extending.md
  - Command line: cli.md
  - API: api.md
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
