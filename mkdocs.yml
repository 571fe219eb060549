site_name: exotrial
site_description: Sprint-task experiments on a 1-DOF knee exoskeleton with emulated inertia compensation
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - search.highlight
markdown_extensions:
  - tables
  - toc:
      permalink: true
nav:
  - Home: index.md
  - Running sessions: operator.md
  - Protocol files: protocols.md
  - Rigs, sensors and commissioning: rigs.md
  - Data and analysis: data.md
  - EMG and motion capture (LSL): lsl.md
  - Simulation notes: simulation.md
  - Safety case: safety.md
  - Architecture and contributing: architecture.md
validation:
  links:
    anchors: warn
