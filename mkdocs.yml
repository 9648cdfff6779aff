# The documentation site: `mkdocs build --strict` (tests/test_docs.py builds it; a broken link or a page left
# out of the navigation fails the suite). `mkdocs serve` to read it while writing.
site_name: bicopter-sitl
site_description: A MAVLink SITL of a tilt-rotor bicopter flown by an LQR/LQG autopilot, with ground-station tools
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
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
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: numpy
            show_source: false
            heading_level: 3
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guides:
      - QGroundControl: guides/qgroundcontrol.md
      - MAVSDK-Python: guides/mavsdk.md
      - MAVProxy: guides/mavproxy.md
      - pymavlink: guides/pymavlink.md
      - Zenoh subscribers: guides/zenoh.md
      - The 3D view (Rerun): guides/view.md
      - Sweeps (Dask): guides/sweeps.md
      - Docker: guides/docker.md
      - The ground station: guides/ground-station.md
      - Wind, battery and failures: guides/world.md
  - The science:
      - Reproducing the paper: science/paper.md
  - Reference:
      - MAVLink interface: reference/mavlink.md
      - The vehicle: reference/vehicle.md
      - Client-paced lockstep: reference/lockstep.md
      - Parameters: reference/parameters.md
      - The vehicle file: reference/vehicle-file.md
      - Zenoh keys: reference/zenoh.md
      - Command line: reference/cli.md
      - Architecture: reference/architecture.md
      - Python API: reference/python.md
  - Results:
      - The demo: results/demo.md
      - The paper, reproduced: results/paper/report.md
      - A sweep: results/sweep/report.md
      - Benchmark: results/benchmark.md
      - Robustness campaigns: results/campaigns.md
  - Development: development.md
  - Changelog: changelog.md
