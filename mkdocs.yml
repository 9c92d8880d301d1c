# The docs site: `mkdocs build --strict` (in .ci/run) or `mkdocs serve`. Pages are docs/;
# the run stores beside the reports (runs/, checkpoints/) are data, not pages.
site_name: bcrl
site_description: Backward curriculum reinforcement learning on JAX
docs_dir: docs
site_dir: site
theme: readthedocs
exclude_docs: |
  runs/
  checkpoints/
  quarantine/
  specs/
  *.parquet
  *.json
nav:
  - Home: index.md
  - Training: guide/training.md
  - Your own environment: api.md
  - Algorithms beyond the paper: guide/algorithms.md
  - Agents, evaluation, loggers: guide/agents.md
  - Compare: guide/compare.md
  - Tuning: guide/tuning.md
  - Search with pruning: guide/search.md
  - Sweeps and Ray: guide/sweeps.md
  - Reproducing the paper: guide/reproduction.md
  - Decisions where the paper is silent: guide/decisions.md
  - Results:
      - Reproduction report: reproduction/report.md
      - Reproduction log: reproduction/README.md
      - Mechanism report: mechanism/report.md
      - Beyond the paper, report: beyond/report.md
      - Beyond the paper, log: beyond/README.md
      - The main job's store: demo/report.md
  - Benchmarks: benchmarks.md
  - Layout of the code: guide/layout.md
  - API reference: reference.md
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 3
            docstring_style: null
            members_order: source
validation:
  links:
    absolute_links: ignore
