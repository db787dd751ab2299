# The two commands of the README: `make demo` and `make test`.  Both set up everything they need
# on a fresh machine (Python 3.11, no venv): system libraries for off-screen VTK, the venv, the
# project.  Set-up is idempotent and skipped when already done.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench system clean refresh-images

system:
	@bash .ci/system-deps

$(PY):
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "make: $(PYTHON) not found; set PYTHON=..." >&2; exit 2; }
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: system $(STAMP)
	$(VENV)/bin/workbench demo

test: system $(STAMP)
	$(PY) -m pytest -n 2 --dist loadgroup -q

bench: system $(STAMP)
	$(PY) -m bench

# Regenerate the committed regression images on purpose (never done implicitly by the tests).
refresh-images: system $(STAMP)
	$(PY) -m pytest tests/workbench/test_regression_images.py --reset_image_cache --update-dsr-cache -q

clean:
	rm -rf $(VENV) build *.egg-info
