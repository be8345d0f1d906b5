# One command per developer task (in the spirit of pydantic-core's Makefile).
# Everything installs from nothing into .venv: `make test` and `make demo` work
# on a fresh machine with only Python 3.11, pip and a Rust toolchain.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.deps-stamp

.PHONY: venv build-dev build test test-rust test-python demo bench calibrate clean lint

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet "maturin>=1.7,<2" "numpy>=1.26,<3" "polars>=1.20,<2" "rich>=13,<15" "pytest>=8" "hypothesis>=6.100" "dask[distributed]>=2024.1" "matplotlib>=3.8"
	touch $(STAMP)

venv: $(STAMP)

# Release build of the extension, installed in the venv (editable python sources).
build: $(STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(BIN)):$$PATH $(BIN)/maturin develop --release --quiet

build-dev: $(STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(BIN)):$$PATH $(BIN)/maturin develop --quiet

test-rust:
	cargo test --release --quiet

test-python: build
	$(BIN)/python -m pytest -q

test: test-rust test-python

demo: build
	$(BIN)/oga demo

bench: build
	$(BIN)/python -m benchmarks

calibrate: build
	$(BIN)/python fixtures/calibration/calibrate_velocity_loops.py --write
	$(MAKE) build
	$(BIN)/python fixtures/calibration/calibrate_kp_max.py --write
	$(MAKE) build
	$(BIN)/python fixtures/calibration/tune_friction_compensation.py --write
	$(MAKE) build

lint:
	cargo clippy --quiet -- -D warnings

clean:
	rm -rf $(VENV) target
