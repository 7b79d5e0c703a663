# pre-commit install  (then ruff, ruff-format and mypy run on every commit)
# The hooks use the project's own environment (`make install`), so versions match CI.
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff
        entry: .venv/bin/ruff check --fix
        language: system
        types: [python]
      - id: ruff-format
        name: ruff-format
        entry: .venv/bin/ruff format
        language: system
        types: [python]
      - id: mypy
        name: mypy
        entry: .venv/bin/mypy skilltransfer tasks
        language: system
        types: [python]
        pass_filenames: false
