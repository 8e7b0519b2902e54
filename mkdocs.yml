site_name: centroid-gym
site_description: Reward centroids for inverse reinforcement learning and transfer in tabular Gymnasium environments
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default

# Serves the benchmark figures and result tables of benchmarks/results/ under results/ (no copies in docs/).
hooks:
  - docs_hooks.py
# The result tables are linked from the benchmark pages, not listed in the navigation.
not_in_nav: |
  /results/*.md

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [., envs]
          options:
            docstring_style: google
            # The docstrings document related parameters together ("cost, budget: ..."),
            # which griffe reads as one unknown, untyped parameter: not an error here.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]

validation:
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Guide:
      - The tabular model: model.md
      - Demonstrations: demonstrations.md
      - Centroids: centroids.md
      - Wrappers and agents: wrappers.md
      - Environments: environments.md
      - Baselines: baselines.md
      - Hard constraints: hard-constraints.md
      - Beyond tabular: classic_control.md
      - Command line: cli.md
      - Distributed sweeps: distributed.md
      - Reliability: reliability.md
      - Contributing: contributing.md
  - Results:
      - Transfer benchmark: transfer.md
      - Benchmarks: benchmarks.md
      - Trust: trust.md
  - API reference:
      - Model and planning: api/model.md
      - Demonstrations: api/data.md
      - Centroids: api/centroids.md
      - Wrappers and agents: api/agents.md
      - Evaluation and plotting: api/evaluation.md
      - Experiments: api/experiments.md
      - Baselines: api/baselines.md
      - Environments: api/envs.md
