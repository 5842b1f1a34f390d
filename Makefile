# Two commands set up a fresh machine: `make demo` and `make test`.
# The venv is created on first use; torch's CPU build is pinned here only (pyproject accepts torch>=2.4).
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
TORCH  ?= torch==2.13.0

.PHONY: install demo test test-all bench pictures lint clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet $(TORCH)
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# The main job (`sphnet demo`: simulate, segment with the bundled model, per-point mIoU) needs the bundled
# weights, which are not trained yet; until they ship, `make demo` runs the transform demo.
demo: install
	$(VENV)/bin/sphnet demo --transforms

test: install
	$(PY) -m pytest -q -m "not slow"

test-all: install
	$(PY) -m pytest -q

# torch-harmonics' wheel pins torch 2.14 and would pull a CUDA build: install it without dependencies.
bench: install
	$(PY) -m pip install --quiet --no-deps torch-harmonics==0.9.3
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	for script in benchmarks/[a-z]*.py; do $(PY) $$script || exit 1; done

# The per-sensor pictures in docs/sensors (range image by label, bird's-eye view).
pictures: install
	$(PY) -m sphnet.data.simulate.pictures docs/sensors

lint: install
	$(VENV)/bin/ruff check src tests benchmarks

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache
