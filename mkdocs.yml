site_name: pgmarl-sumo
site_description: Scheduling inspection fleets in SUMO districts, a learned policy against planners, under runtime closures.
docs_dir: docs
exclude_docs: |
  hooks/
hooks:
  - docs/hooks/cli_reference.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Scenarios and closures:
      - Scenarios: scenarios.md
      - Closures: closures.md
      - The graph adapter: adapter.md
  - Closure information and route weights: knowledge.md
  - Strategies (dispatch, commitment): strategies.md
  - The grid world and the paper:
      - The grid world: grid.md
      - The paper: paper.md
  - Sweeps: sweeps.md
  - RL environments: envs.md
  - What you can rely on: reliability.md
  - Outputs and metrics:
      - Output folders: outputs.md
      - Metrics and intervals: metrics.md
  - Results:
      - Overview: results/index.md
      - "SUMO: an equal race": results/sumo-race.md
      - "SUMO: a race worth running": results/race.md
      - "SUMO: closure information": results/closure-info.md
      - "SUMO: the study": results/study.md
      - "Policies across worlds": results/policies.md
      - "The grid: paper, ablation, planners": results/grid.md
      - "PPO against the tabular learner": results/ppo.md
      - "Learning experiments (pre-registered)": results/learning.md
  - Benchmarks: benchmarks.md
  - CLI reference: cli.md
  - Changelog: changelog.md
