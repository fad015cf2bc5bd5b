# The documentation site: `mkdocs build --strict` (tests/test_docs.py runs it in CI).
site_name: arm3dof
site_description: Simulation, tuning and learning control of a 3-DOF articulated robot arm (thesis reproduction)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: mkdocs
nav:
  - Home: index.md
  - Installation: install.md
  - Commands and outputs: outputs.md
  - Environment and RL: environment.md
  - Robustness and Ray: robustness.md
  - Constrained MPC: cmpc.md
  - Friction and integration: friction.md
  - Reproducibility across CPUs: reproducibility.md
  - Timings and benchmarks: timings.md
  - Reports:
      - Index: reports/README.md
      - Thesis reproduction: reports/thesis/README.md
      - tune-pid: reports/tune-pid/report.md
      - tune-mpc: reports/tune-mpc/report.md
      - Comparison: reports/comparison/README.md
      - Robustness: reports/robustness/README.md
      - Robust tuning: reports/robust-tuning/report.md
      - Robust tuning, evaluation: reports/robust-tuning-evaluation/README.md
      - Robust MPC tuning: reports/robust-tuning-mpc/report.md
      - Robust constrained-MPC tuning: reports/robust-tuning-cmpc/report.md
      - Robust PID, equal budget: reports/robust-tuning-pid-budget/report.md
      - Robust MPC tuning, GA seed 1: reports/robust-tuning-seeds/mpc-seed1/report.md
      - Robust MPC tuning, GA seed 2: reports/robust-tuning-seeds/mpc-seed2/report.md
      - Robust constrained-MPC tuning, GA seed 1: reports/robust-tuning-seeds/cmpc-seed1/report.md
      - Robust constrained-MPC tuning, GA seed 2: reports/robust-tuning-seeds/cmpc-seed2/report.md
      - Robust PID, equal budget, GA seed 1: reports/robust-tuning-seeds/pid-seed1/report.md
      - Robust PID, equal budget, GA seed 2: reports/robust-tuning-seeds/pid-seed2/report.md
      - Tournament: reports/tournament/README.md
      - RL policies: reports/rl/README.md
      - RL evaluation: reports/rl-evaluation/README.md
  - API reference: api.md
  - Changelog: changelog.md
hooks:
  - docs/hooks.py
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
validation:
  nav:
    omitted_files: warn
  links:
    not_found: warn
    absolute_links: warn
    unrecognized_links: warn
exclude_docs: |
  hooks.py
