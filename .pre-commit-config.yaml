# The checks CI runs first (.ci/run), before each commit: `pip install pre-commit && pre-commit install`.
# Local hooks use the tools of the active environment (`pip install -e '.[test]'`), so they need no
# download and check with the versions CI uses.
repos:
  - repo: local
    hooks:
      - id: ruff-check
        name: ruff check
        entry: ruff check --force-exclude
        language: system
        types_or: [python, pyi, jupyter]
      - id: ruff-format
        name: ruff format --check
        entry: ruff format --check --force-exclude
        language: system
        types_or: [python, pyi, jupyter]
      - id: mypy
        name: mypy (bikejax/, as configured in pyproject.toml)
        entry: mypy
        language: system
        pass_filenames: false
        files: ^bikejax/.*\.py$
