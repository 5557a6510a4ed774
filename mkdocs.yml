site_name: fleet_env
site_description: Leader-follower formation control with EKF-SLAM as a PettingZoo/Gymnasium multi-agent RL environment
docs_dir: docs
exclude_docs: |
  *.py
theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections
    - navigation.indexes
# every link, anchor and nav entry is checked; `mkdocs build --strict` fails on any warning
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
# env cards and results pages are generated from the code and benchmarks/results
hooks:
  - docs/site_hooks.py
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
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            extensions:
              - docs/site_hooks.py:RstRoles
            show_source: false
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
nav:
  - Home: index.md
  - Overview: overview.md
  - Tutorials:
      - tutorials/first_steps.md
      - tutorials/train.md
      - tutorials/benchmarl.md
      - tutorials/evaluate.md
      - tutorials/wrappers.md
      - tutorials/formation.md
      - tutorials/ray_cluster.md
  - Environments: []      # filled in by docs/site_hooks.py: the thesis task, then TASKS
  - Fleet management: fleet_management.md
  - Action interfaces: action_modes.md
  - The leader: leader.md
  - Moving objects in SLAM: slam_moving.md
  - Reactive leader: reactive_leader.md
  - Obstacles: obstacles.md
  - Results: []           # filled in by docs/site_hooks.py from benchmarks/results
  - API reference:
      - reference/fleet_env.md
      - reference/fleet_env.envs.md
      - reference/fleet_env.config.md
      - reference/fleet_env.tasks.md
      - reference/fleet_env.presets.md
      - reference/fleet_env.fleet.md
      - reference/fleet_env.world.md
      - reference/fleet_env.slam.md
      - reference/fleet_env.control.md
      - reference/fleet_env.actions.md
      - reference/baselines.md
      - reference/baselines.training.md
