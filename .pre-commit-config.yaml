# pre-commit hooks (`.venv/bin/pre-commit install` once; `pre-commit run --all-files` by hand).
# Every hook is local and uses the venv's own tools (`make .venv/.installed-stamp` installs
# ruff, nbqa and pre-commit from locks/test.txt), so they run offline at the pinned versions.
# The [tool.ruff] section of pyproject.toml configures ruff for both the files and the notebooks.
default_language_version:
  python: python3
exclude: ^(tests/submissions/|student-edition/|site/_build/|test-artifacts/)
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (lint, with the safe fixes)
        entry: .venv/bin/ruff check --fix --force-exclude
        language: system
        types_or: [python, pyi]
      - id: ruff-format
        name: ruff format
        entry: .venv/bin/ruff format --force-exclude
        language: system
        types_or: [python, pyi]
      - id: nbqa-ruff
        name: ruff on notebook code cells (nbQA)
        entry: .venv/bin/nbqa ruff --fix
        language: system
        types: [jupyter]
      - id: notebook-size
        name: notebooks under the 1 MB budget
        entry: .venv/bin/python tools/notebook_size.py --max-bytes 1000000
        language: system
        types: [jupyter]
      - id: numpydoc
        name: numpydoc validation of the public API (tests/test_api.py)
        entry: .venv/bin/python -m pytest tests/test_api.py -q -p no:nbval -p no:cacheprovider -o addopts= -k "numpydoc or notes or docstring or imports"
        language: system
        pass_filenames: false
        files: ^camcourse/.*\.py$
      - id: release-in-sync
        name: released exercises match their sources (camcourse release --check)
        entry: .venv/bin/camcourse release --check
        language: system
        pass_filenames: false
        files: ^(exercises/|camcourse/grading/)
