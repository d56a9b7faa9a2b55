site_name: biped_pin
site_description: Design, simulate and certify single-DOF linkage-coordinated planar bipeds with Pinocchio
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Your own biped: tutorials/your-own-biped.md
      - Your own target gait: tutorials/your-own-target-gait.md
      - A script of your own: tutorials/a-script-of-your-own.md
      - Examples and the notebook: tutorials/examples.md
  - The mechanism and its conventions: mechanism.md
  - The paper's example, our reading: paper-reading.md
  - Dynamics, walking and stability: walking-and-stability.md
  - The main job: main-job.md
  - Designs of your own: designs-of-your-own.md
  - The walking envelope: envelope.md
  - Design and model files: files.md
  - Model files and interop: interop.md
  - Speed: speed.md
  - Sweeps and the cluster: sweeps.md
  - Robustness: robustness.md
  - Guarantees: guarantees.md
  - Readings of the paper: readings.md
  - CLI: cli.md
  - API reference: api.md
  - Changelog: changelog.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # Types come from the annotations; a parameter without one (duck-typed) is not an error.
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 3
            members_order: source
            show_signature_annotations: true
            separate_signature: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
