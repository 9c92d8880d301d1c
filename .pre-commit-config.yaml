# pre-commit install  (then ruff runs on every commit, as .ci/run does; offline: the ruff of the
# project's own test extra, so the version is the pinned one)
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check
        language: system
        types: [python]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check
        language: system
        types: [python]
