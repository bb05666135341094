# Everything a fresh machine needs: `make lab` starts the course, `make test` runs the suite.
# Each role installs its own lock (locks/ROLE.txt, pinned with hashes for every platform):
#   lab   JupyterLab, the explorers, the library         (students, lecturers)
#   grade release and batch grading in fresh kernels     (TAs)
#   docs  the static course website                      (make site)
#   test  all of the above plus the test tools           (make test, CI)
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip install --quiet --require-hashes
STAMP  := $(VENV)/.installed-stamp
ROLES  := lab grade docs test
# Keyboard settings for RISE slideshows (docs/slideshow.md); a wheel installs them as data files,
# an editable install does not, so the venv rules copy them.
SLIDES := camcourse/data/camcourse-slideshow.json
# JupyterLab's page config: no favicon swap on every busy/idle of the kernel (issue 15), which
# each slider step caused twice (two icon fetches on the page's main thread, ~10 ms per key press).
PAGECFG := camcourse/data/camcourse-page-config.json
PAGECFG_DIR := $(VENV)/etc/jupyter/labconfig/page_config.d

.PHONY: lab test test-fast notebooks format lint bench figures structure site student-edition lock clean

# The venv itself, with the pinned pip and setuptools (the editable install builds without isolation).
$(VENV)/.build-stamp: locks/build.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) -r locks/build.txt
	touch $@

# One stamp per role; the test role (the full install) keeps its historical name.
$(STAMP): $(VENV)/.build-stamp locks/test.txt pyproject.toml $(SLIDES) $(PAGECFG)
	$(PIP) -r locks/test.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	install -D -m 644 $(SLIDES) $(VENV)/share/jupyter/lab/settings/overrides.d/$(notdir $(SLIDES))
	install -D -m 644 $(PAGECFG) $(PAGECFG_DIR)/$(notdir $(PAGECFG))
	touch $@

$(VENV)/.%-stamp: $(VENV)/.build-stamp locks/%.txt pyproject.toml $(SLIDES) $(PAGECFG)
	$(PIP) -r locks/$*.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	install -D -m 644 $(SLIDES) $(VENV)/share/jupyter/lab/settings/overrides.d/$(notdir $(SLIDES))
	install -D -m 644 $(PAGECFG) $(PAGECFG_DIR)/$(notdir $(PAGECFG))
	touch $@

lab: $(VENV)/.lab-stamp
	$(VENV)/bin/camcourse lab

test: $(STAMP)
	@command -v bwrap >/dev/null || echo "note: bubblewrap (bwrap) not found: camcourse grade refuses to grade without it and its sandbox tests skip (apt-get install bubblewrap)"
	MPLBACKEND=Agg $(PY) -m pytest

# The fast unit subset (about a minute): no long runs, no browser, no notebooks, no real photographs.
# Same as `pytest --fast`; the markers are listed in pyproject.toml ([tool.pytest.ini_options]).
test-fast: $(STAMP)
	MPLBACKEND=Agg $(PY) -m pytest -m "not slow and not browser and not notebooks and not data"

# Re-execute the lecture notebooks in the pinned environment and store them in canonical form
# (tools/notebooks.py: fixed hash seed, no timestamps, stable widget ids), then check the 1 MB budget.
# NOTEBOOKS=notebooks/03-camera-model.ipynb re-runs one; the git diff afterwards is the change.
NOTEBOOKS ?= notebooks/*.ipynb
notebooks: $(STAMP)
	nice -n 15 $(PY) tools/notebooks.py $(NOTEBOOKS)
	$(PY) tools/notebook_size.py $(NOTEBOOKS)

# The formatter and ruff's safe fixes over the whole repository (pyproject's [tool.ruff]).
format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

# Read-only: what `make format` would leave to fix by hand.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: $(STAMP)
	MPLBACKEND=Agg $(PY) benchmarks/run.py

figures: $(VENV)/.lab-stamp
	MPLBACKEND=Agg $(VENV)/bin/camcourse figures -o figures

# Structure measures (issue 14): lines per module and function outside docstrings, import cycles,
# repeated code; exits 1 over the limits (tools/structure.py, standard library only).
structure:
	$(PYTHON) tools/structure.py

# The course website from the committed notebooks (not re-executed), in site/_build/html.
site: $(VENV)/.docs-stamp
	MPLBACKEND=Agg $(PY) site/build.py -o site/_build/html

# What students get: lectures, student exercises, library, course map; no solutions.
student-edition: $(VENV)/.lab-stamp
	rm -rf student-edition
	$(VENV)/bin/camcourse release --edition student -o student-edition

# Re-resolve every lock after changing dependencies in pyproject.toml. Existing pins are kept
# where they still fit (uv prefers them), so only what the change needs moves. The test lock is
# resolved first and constrains the others, so every role runs the same versions.
UV_VERSION := 0.13.15
UV         := .tools/bin/uv
COMPILE    := $(UV) pip compile --quiet --universal --python-version 3.11.5 --generate-hashes \
              --annotation-style line

$(UV):
	$(PYTHON) -m venv .tools
	.tools/bin/python -m pip install --quiet uv==$(UV_VERSION)

lock: $(UV)
	$(COMPILE) locks/build.in -o locks/build.txt
	$(COMPILE) pyproject.toml --extra test -o locks/test.txt
	for role in lab grade docs; do \
	  $(COMPILE) pyproject.toml --extra $$role -c locks/test.txt -o locks/$$role.txt || exit 1; \
	done
	cp locks/lab.txt binder/requirements.txt

clean:
	rm -rf $(VENV) .tools build *.egg-info site/_build
