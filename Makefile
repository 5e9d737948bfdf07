# Two entry points for a fresh machine (see README):
#   make demo   - create .venv, install cablehaptics, run the demo on the simulated device
#   make test   - create .venv, install cablehaptics with its test extras, run ruff and pytest
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# One BLAS thread per process: tests run in 2 xdist workers, and small dense solves are slower
# (and far noisier) when BLAS threads oversubscribe the 2 cores.
export OMP_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1

.PHONY: demo test bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[test,rigid,dask,fast,hardware,viewer,mesh]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/cablehaptics demo --out runs/demo

test: $(STAMP)
	@# Debian's Chromium for the live view's browser test (installed when missing and root)
	@command -v chromium >/dev/null 2>&1 || [ "$$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1 || \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null)
	$(BIN)/ruff check src tests examples
	$(BIN)/python -m pytest -n 2 -q; rc=$$?; if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 1; fi; exit $$rc

bench: $(STAMP)
	$(BIN)/cablehaptics bench --json bench.json

clean:
	rm -rf $(VENV) build dist src/*.egg-info
