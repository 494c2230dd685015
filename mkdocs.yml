site_name: gfopt
site_description: Design, analysis and firmware export of gyro-free IMUs built from MEMS accelerometers
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks/gfopt_docs.py
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              # The docstrings name several parameters in one entry ("a, b: ...") and
              # leave types to the signatures; neither is an error here.
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.superfences
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Guides:
      - Architecture: architecture.md
      - Search: search.md
      - Simulation: simulate.md
      - Recordings: recording.md
      - Calibration: calibration.md
      - Estimation: estimate.md
      - Firmware: firmware.md
      - MATLAB files: matlab.md
      - Placement files: placement.md
      - Sweeps: sweep.md
  - CLI reference: cli.md
  - API reference:
      - api/index.md
      - Layout and files: api/layout.md
      - Geometry and the CRB: api/geometry.md
      - Symbolic layer: api/symbolic.md
      - Catalogue: api/catalogue.md
      - Search: api/search.md
      - Simulation: api/simulate.md
      - Recordings: api/recording.md
      - Calibration: api/calibrate.md
      - Estimation: api/estimate.md
      - Export: api/export.md
      - Firmware and FIL: api/firmware.md
      - Sweeps and studies: api/study.md
      - Errors: api/errors.md
  - Studies: studies.md
  - Notebooks: notebooks.md
