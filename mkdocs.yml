site_name: riskenv
site_description: Benchmark multi-robot collision avoidance under perception uncertainty.
repo_url: https://github.com/riskenv/riskenv
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
    - toc.follow

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

hooks:
  - tools/docs/hooks.py

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # A few Args sections document two parameters on one line ("a, b: ...").
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            extensions:
              - tools/docs/sphinx_roles.py:SphinxRoles
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_if_no_docstring: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            members_order: source
            heading_level: 2
            merge_init_into_class: true
            filters: ["!^_"]

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The environment: environment.md
  - Sensing: sensing.md
  - Evaluating controllers: evaluating.md
  - The MPC: mpc.md
  - Safety: safety.md
  - Is α calibrated?: calibration.md
  - Baselines: baselines.md
  - "Learning: PPO and TorchRL": learning.md
  - Speed: speed.md
  - Reliability and faults: reliability.md
  - API reference:
      - api/index.md
      - riskenv: api/riskenv.md
      - Scenarios: api/scenarios.md
      - Simulation: api/sim.md
      - Environment: api/envs.md
      - Episodes: api/episodes.md
      - Backends: api/backends.md
      - Sweeps: api/sweep.md
      - Results: api/results.md
      - Evaluation: api/evaluate.md
      - Calibration: api/calibrate.md
      - Controllers: api/controllers.md
      - Baselines: api/baselines.md
