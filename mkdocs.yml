site_name: bikejax
site_description: Dynamics of the Whipple-Carvallo bicycle in JAX
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
nav:
  - Home: index.md
  - Guide:
      - A guide to bikejax: guide.md
      - Conventions and validation: conventions.md
      - The command line: cli.md
      - Simulation: simulation.md
      - Design optimization: design.md
  - Methods:
      - Linear stability: linear_stability.md
      - The multibody bicycle: multibody.md
      - A bicycle composed of parts: composition.md
      - The leaning rider: rider.md
      - Tyres: tyres.md
      - The rider's passive arms: arms.md
      - Equations of motion: equations_of_motion.md
      - The integrator: integrator.md
      - Steady turns: steady_turns.md
      - Handling: handling.md
      - Control: control.md
      - The basin of recovery: recovery.md
      - The Kooijman 2008 experiment and fitting: experiment.md
      - Parametric studies: studies.md
      - Departures from Pappalardo et al. 2021: departures.md
  - Performance:
      - Performance: performance.md
      - Two XLA CPU faults: xla_notes.md
  - Development: development.md
  - API reference:
      - bikejax: api/bikejax.md
      - bikejax.plot: api/plot.md
      - bikejax.pappalardo2021: api/pappalardo2021.md
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            heading_level: 3
            filters: ["!^_"]
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
