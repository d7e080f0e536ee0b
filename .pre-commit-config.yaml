# pre-commit hooks (pip install -e ".[dev]"; pre-commit install). The same checks as `make lint`:
# ruff check (lint + docstrings), ruff format, mypy and the import-linter layer contracts.
# mypy and lint-imports run as local hooks in the project's own environment (they need its dependencies).
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff-check
        files: ^(mic_pin|controllers|tests|benchmarks|urdf)/
      - id: ruff-format
        files: ^(mic_pin|controllers|tests|benchmarks|urdf)/
  - repo: local
    hooks:
      - id: mypy
        name: mypy
        entry: python -m mypy
        language: system
        types: [python]
        pass_filenames: false
      - id: lint-imports
        name: lint-imports (layer contracts)
        entry: lint-imports
        language: system
        types: [python]
        pass_filenames: false
