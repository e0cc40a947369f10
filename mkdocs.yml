# The documentation site: `pip install -e ".[docs]" && mkdocs build --strict` (the site goes to site/).
# Everything is served from docs/: no fonts, scripts or styles are loaded from the internet.
site_name: ptc-env
site_description: Prescribed-time consensus of high-order multi-agent systems as a PettingZoo benchmark
docs_dir: docs
site_dir: site
strict: true

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  font: false
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - toc.follow
  palette:
    scheme: default
    primary: indigo
    accent: indigo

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
            show_symbol_type_heading: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: false
            separate_signature: true
            line_length: 100

markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight:
      anchor_linenums: false
  - pymdownx.inlinehilite
  - pymdownx.arithmatex:
      generic: true

extra_css:
  - stylesheets/extra.css

# MathJax 3 (Apache-2.0), vendored under docs/javascripts/mathjax/ so that the math is typeset offline.
extra_javascript:
  - javascripts/mathjax-config.js
  - javascripts/mathjax/tex-chtml.js

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The simulator core: simulator.md
  - Benchmark tasks:
      - tasks/index.md
      - consensus_nominal_v0: tasks/consensus_nominal_v0.md
      - consensus_disturbed_v0: tasks/consensus_disturbed_v0.md
      - consensus_delayed_v0: tasks/consensus_delayed_v0.md
      - consensus_disturbed_g1_v0: tasks/consensus_disturbed_g1_v0.md
      - consensus_disturbed_ring50_v0: tasks/consensus_disturbed_ring50_v0.md
      - consensus_disturbed_ring200_v0: tasks/consensus_disturbed_ring200_v0.md
      - consensus_disturbed_tf3_v0: tasks/consensus_disturbed_tf3_v0.md
      - consensus_mismatch_v0: tasks/consensus_mismatch_v0.md
      - consensus_multisine_v0: tasks/consensus_multisine_v0.md
      - consensus_delayed2_v0: tasks/consensus_delayed2_v0.md
      - consensus_dropout_v0: tasks/consensus_dropout_v0.md
      - consensus_noisy_v0: tasks/consensus_noisy_v0.md
      - consensus_saturated_v0: tasks/consensus_saturated_v0.md
      - consensus_held_input_v0: tasks/consensus_held_input_v0.md
      - consensus_outage_v0: tasks/consensus_outage_v0.md
  - Scripted protocols:
      - protocols/index.md
      - The paper's TBG protocols: protocols/tbg.md
      - Sampled-data TBG protocols: protocols/sampled.md
      - "Sampled-data robustness: derivation": sampled_robust.md
      - Linear consensus: protocols/linear-consensus.md
      - Prescribed-time, time-varying gain: protocols/prescribed-time-tvg.md
      - Specified-time motion planning: protocols/specified-time.md
      - Fixed-time: protocols/fixed-time.md
  - Results: results.md
  - Benchmark methodology: benchmark.md
  - Scoring your own controller: own-controller.md
  - Reproduction of the paper: reproduction.md
  - Measurements: measurements.md
  - Performance: performance.md
  - Reliability: reliability.md
  - Ecosystem: ecosystem.md
  - API reference:
      - api/index.md
      - Environment: api/env.md
      - Configuration: api/config.md
      - Tasks: api/tasks.md
      - Rollouts: api/rollout.md
      - Simulator core: api/core.md
      - Metrics: api/metrics.md
      - Rendering: api/render.md
      - Policies: api/policy.md
      - Registry: api/registry.md
      - Benchmark and evaluation: api/harness.md
      - Training: api/train.md
      - VecEnv: api/vec-env.md
