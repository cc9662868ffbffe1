# The checks CI runs before the tests: `pre-commit install` once, then they run on every
# commit (`pre-commit run --all-files` to run them by hand). Configuration of both tools
# is in pyproject.toml.
repos:
  - repo: https://github.com/astral-sh/ruff-pre-commit
    rev: v0.17.7
    hooks:
      - id: ruff
      - id: ruff-format
  - repo: local
    hooks:
      # mypy runs from the environment the package is installed in (it needs numpy,
      # pydantic and its plugin), over the packages pyproject.toml lists.
      - id: mypy
        name: mypy
        entry: python3 -m mypy
        language: system
        types: [python]
        pass_filenames: false
