# The documentation site: `pip install -e '.[docs]' && mkdocs serve` (or `mkdocs build --strict`,
# what CI and tests/test_site.py run). The API reference, the TOML schema and the command-line
# pages are generated when the site is built (docs/hooks.py, docs/gen_reference.py).
site_name: jaxne
site_description: >-
  A JAX simulator of distributed Nash-equilibrium seeking in coalition games among uncertain
  Euler-Lagrange agents.
strict: true
docs_dir: docs
exclude_docs: |
  *.py
  *.json
  *.npz
  __pycache__/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      toggle: {icon: material/weather-night, name: dark mode}
    - scheme: slate
      toggle: {icon: material/weather-sunny, name: light mode}

hooks:
  - docs/hooks.py

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - autorefs
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/griffe_roles.py:SphinxRoles
            docstring_style: null
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: false
            separate_signature: true
            signature_crossrefs: false
            members_order: source
            heading_level: 2
            filters: ["!^_"]
            show_if_no_docstring: false
            merge_init_into_class: true
            show_bases: false

validation:
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - tutorials/index.md
      - Your own game and its certificate: tutorials/your-game.md
      - Your game in the loop: tutorials/your-loop.md
      - Your own plant: tutorials/your-plant.md
      - The paper's swarm: tutorials/paper-swarm.md
      - Monte Carlo on two-link arms: tutorials/monte-carlo.md
      - Tuning, sensitivities, the Pareto front: tutorials/tuning.md
      - Beyond the ideal model: tutorials/realism.md
      - Several devices and machines: tutorials/devices.md
  - How-to:
      - Gradients through a rollout: how-to/gradients.md
      - Re-plot and animate a run: how-to/replot.md
      - Resume an interrupted study: how-to/resume.md
      - Sweep a setting: how-to/sweeps.md
      - Run on a cluster: how-to/clusters.md
  - Explanation:
      - The algorithm, block by block: explanation/algorithm.md
      - What a certificate proves: explanation/certificates.md
      - Why sigma: explanation/sigma.md
      - How tuning works: explanation/tuning.md
      - "Tuning measured: coupled arms": tuning/coupled-arms.md
      - Where the algorithm breaks: explanation/limits.md
      - Reading notes and errata: NOTES.md
      - Architecture: architecture.md
  - Reference:
      - reference/index.md
      - Scenario files (TOML): reference/toml.md
      - Command line: reference/cli.md
      - Result files: reference/results.md
      - reference/api/
  - Benchmarks: benchmarks.md
  - Faults and bad input: faults.md
