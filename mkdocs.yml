# The docs site: pip install -e '.[docs]', then `mkdocs serve` (at a desk) or
# `mkdocs build --strict` (what .ci/run does; the site goes to site/, which git ignores).
site_name: testbed
site_description: A physics testbed for mobile-robot localization and navigation in indoor worlds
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

# The docs' scripts, the scenario files they sweep and the sweep folders' JSON are the
# repository's, not the site's.
exclude_docs: |
  *.py
  *.toml
  results/*/

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guides:
      - Worlds: guides/worlds.md
      - From a ROS map: guides/ros-maps.md
      - Generated worlds: guides/generated-worlds.md
      - Scenarios: guides/scenarios.md
      - Faults and recovery: guides/faults.md
      - Sweeps and Ray: guides/sweeps.md
      - Using it in CI: guides/ci.md
      - Plug-ins: guides/plugins.md
      - A new sensor: guides/new-sensor.md
      - Use it with ROS 2: guides/ros2.md
  - Reference:
      - Scenario files: reference/scenario-files.md
      - World files: reference/world-files.md
      - Results files: reference/results.md
      - ROS 2 bag topics: reference/bag-topics.md
      - Output files and recordings: reference/outputs.md
      - The command line: reference/command-line.md
      - The Python API: reference/python-api.md
  - The model:
      - The method: model/index.md
      - A run, tick by tick: model/run.md
      - The robot and its physics: model/robot.md
      - The tyres and the floor: model/tyre.md
      - The filters: model/filters.md
      - Perception: model/perception.md
      - Calibration: model/calibration.md
      - Planning: model/planning.md
  - Results: results/index.md
  - What a run costs: costs.md
  - Development: development.md
