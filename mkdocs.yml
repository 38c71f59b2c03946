site_name: IBVS-NMPC validation harness
site_description: Is a vision-based obstacle-avoidance guidance law for a fixed-wing UAV ready to fly?
strict: true
exclude_docs: |
  gen_reference.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
plugins:
  - search
  - gen-files:
      scripts:
        - docs/gen_reference.py
        - docs/gen_studies.py
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            members_order: source
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Guides:
      - Commands at a glance: guide/commands.md
      - harness run: guide/run.md
      - harness validate: guide/validate.md
      - harness batch: guide/batch.md
      - harness falsify: guide/falsify.md
      - harness estimate: guide/estimate.md
      - harness report: guide/report.md
      - harness replay and telemetry: guide/telemetry.md
      - harness bench: guide/bench.md
      - The camera in the loop: guide/camera.md
      - Perception error models: guide/perception-error-models.md
      - Navigation in the loop: guide/navigation.md
  - Concepts:
      - Verdicts, margins, readiness: concepts/verdicts.md
      - Scenarios: concepts/scenarios.md
      - Random streams and reproducibility: concepts/reproducibility.md
      - The closed loop and its protocols: concepts/closed-loop.md
      - Bad input: concepts/bad-input.md
  - Design:
      - The code, in the order the data flows: design/layout.md
      - Conventions, and how we read the paper: design/conventions.md
      - The paper's system and our choices: design/paper.md
      - The JSBSim plant and the autopilot: design/jsbsim.md
      - Law variants: design/law-variants.md
      - Performance: design/performance.md
  - Results:
      - The studies: results/studies.md
      - Every study, page by page: results/every-study.md
      - Point-mass plant: results/pointmass.md
      - JSBSim plant: results/jsbsim.md
      - Falsification methods: results/falsify-methods.md
      - Perception error model: results/perception-model.md
  - Reference:
      - Scenario keys: reference/scenario-keys.md
      - Command line: reference/cli.md
      - Input files: reference/input-files.md
      - Output files: reference/output-files.md
      - Trace columns: reference/trace-columns.md
      - Python API: reference/api.md
  - Contributing: contributing.md
  - Changelog: changelog.md
