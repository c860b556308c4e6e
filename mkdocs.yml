site_name: robofish
site_description: >-
  A ROS 2 Jazzy node suite in Python for multi-joint robotic fish: one general kinematic
  model (CPG + travelling wave) for cruising, C-, S- and small-radius turns.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - search.highlight
    - content.code.copy

# the parameter tables of the node pages, generated from the nodes' declarations
hooks:
  - docs/hooks/parameters.py

exclude_docs: |
  hooks/

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            # the suite annotates no types: the docstrings say what each value is
            docstring_options:
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_if_no_docstring: false
            filters: ['!^_']

nav:
  - Home: index.md
  - Install: install.md
  - Guides:
      - Simulate and sweep: guides/simulate.md
      - 'The real fish: servo board and camera': guides/real-fish.md
      - Track and analyze: guides/analyze.md
      - '`fish up`, bags and two computers': guides/bringup.md
      - Foxglove: guides/foxglove.md
      - The pilot: guides/pilot.md
      - A learned pilot: guides/learned-pilot.md
      - Calibrate and design gaits: guides/calibrate.md
      - CFD kinematics: guides/cfd.md
  - Reference:
      - The ROS contract: reference/contract.md
      - One robot, one file: reference/robot.md
      - cpg: reference/cpg.md
      - sim: reference/sim.md
      - Virtual camera: reference/camera.md
      - Servo driver: reference/servo-driver.md
      - Tracker: reference/tracker.md
      - Camera (fish-camera): reference/fish-camera.md
      - Pilot: reference/pilot.md
      - Foxglove bridge: reference/foxglove.md
  - The model:
      - The model: model.md
      - Implementation notes: model-notes.md
  - Development:
      - Tests, benchmarks, layout: development.md
      - Design changes: design-changes.md
  - API reference:
      - api/index.md
      - fish_msgs_py: api/fish_msgs_py.md
      - fish_cpg: api/fish_cpg.md
      - fish_dynamics_sim: api/fish_dynamics_sim.md
      - fish_servo_driver: api/fish_servo_driver.md
      - fish_tracker: api/fish_tracker.md
      - fish_pilot: api/fish_pilot.md
      - fish_learn: api/fish_learn.md
      - fish_bringup: api/fish_bringup.md
