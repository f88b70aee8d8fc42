site_name: auvtrack
site_description: Nonlinear tracking control of an AUV in the horizontal plane, with a fast verified simulator
docs_dir: docs
site_dir: site
strict: true
use_directory_urls: false  # pages are files: the site works opened from disk (file://)
exclude_docs: |
  _hooks/

hooks:
  - docs/_hooks/generate.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    scheme: default
    primary: indigo
  font: false  # the system's fonts: the site loads nothing from the network

extra:
  polyfills:  # the offline search's Web Worker shim, shipped (not fetched from a CDN)
    - assets/javascripts/iframe-worker-shim.js

plugins:
  - search
  - offline  # search works from file:// too (the index is bundled as a script)
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:  # the docstrings' reST inline markup and lists read as Markdown
              - docs/_hooks/rst_docstrings.py:ReSTDocstrings
            docstring_style: sphinx
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.arithmatex:
      generic: true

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

nav:
  - Home: index.md
  - Tutorials:
      - tutorials/index.md
      - Quick start: tutorials/quick-start.md
      - Reproducing the seed: tutorials/reproduce.md
      - Your own law: tutorials/own-law.md
      - A Monte Carlo campaign: tutorials/monte-carlo.md
      - Prototyping in plain Python: tutorials/plain-python.md
      - Gymnasium: tutorials/gymnasium.md
      - Identifying your vehicle: tutorials/identify.md
      - Robust tuning: tutorials/tuning.md
  - How-to guides:
      - how-to/index.md
      - Scenario files and --set: how-to/scenario-files.md
      - SI units: how-to/si-units.md
      - Vehicles: how-to/vehicles.md
      - Ocean currents: how-to/currents.md
      - Sensors and navigation filter: how-to/estimation.md
      - Paths: how-to/paths.md
      - Maneuvers: how-to/maneuvers.md
      - Feasibility and shaping: how-to/feasibility.md
      - NMPC: how-to/nmpc.md
      - python-control: how-to/python-control.md
      - Dask: how-to/dask.md
      - ROS 2 and rosbag2: how-to/ros2.md
  - Reference:
      - reference/index.md
      - Command line: reference/cli.md
      - TOML schema: reference/schema.md
      - Output formats: reference/outputs.md
      - The law contract: reference/law-contract.md
      - Python API:
          - reference/api/index.md
  - Explanation:
      - explanation/index.md
      - The model and the seed's printed errors: explanation/model.md
      - The rudder unit: explanation/rudder-unit.md
      - "Fig. 4: sliding control against the 20 % disturbance": explanation/fig4-disturbance.md
      - Currents and relative velocity: explanation/currents.md
      - The batch engine's determinism: explanation/determinism.md
      - The shape of the code: explanation/architecture.md
  - Performance: performance.md
  - The reproduction: reproduction.md
  - Changelog: changelog.md
  - Migration: migration.md
  - Contributing: contributing.md
