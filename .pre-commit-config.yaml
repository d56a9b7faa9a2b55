# The same checks as CI (.ci/lint: ruff check, ruff format --check, mypy), with the pinned tools of
# the `dev` extra installed in .venv (`pip install -e '.[dev]'`); `pre-commit install` once.
repos:
  - repo: local
    hooks:
      - id: ci-lint
        name: ruff check, ruff format --check, mypy (.ci/lint)
        entry: bash .ci/lint
        language: system
        pass_filenames: false
        types_or: [python, pyi, toml]
