# One command per developer task (in the spirit of pydantic-core's Makefile).
# Everything installs from nothing into .venv: `make test` and `make demo` work
# on a fresh machine with only Python 3.11, pip and a Rust toolchain.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.deps-stamp

.PHONY: venv build-dev build test test-rust test-python demo bench calibrate clean lint wheel wheel-check

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet "maturin>=1.12.1,<2" "numpy>=1.26,<3" "polars>=1.20,<2" "rich>=13,<15" "pytest>=8" "hypothesis>=6.100" "dask[distributed]>=2024.1" "matplotlib>=3.8"
	touch $(STAMP)

venv: $(STAMP)

MATURIN := VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(BIN)):$$PATH $(BIN)/maturin

# Release build of the extension, installed in the venv (editable python sources).
# The extension is abi3 (_core.abi3.so); a per-version _core.cpython-*.so left by an
# older build would be imported first, so it goes.
build: $(STAMP)
	rm -f python/oga_rs/_core.cpython-*.so
	$(MATURIN) develop --release --quiet

# The one wheel a user installs (cp311-abi3: CPython 3.11 and later). Same interpreter,
# features and profile as `build`, so cargo reuses its artifacts and only packs.
wheel: build
	rm -f target/wheels/oga_rs-*.whl
	$(MATURIN) build --release --quiet --interpreter $(abspath $(BIN))/python --out target/wheels

# Install that wheel into a fresh venv and run the main job from an empty folder.
wheel-check: wheel
	.ci/wheel-check target/wheels $(PYTHON)

build-dev: $(STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(BIN)):$$PATH $(BIN)/maturin develop --quiet

test-rust:
	cargo test --release --quiet

test-python: build
	$(BIN)/python -m pytest -q

test: test-rust test-python wheel-check

demo: build
	$(BIN)/oga demo

bench: build
	$(BIN)/python -m benchmarks

calibrate: build
	$(BIN)/python fixtures/calibration/calibrate_velocity_loops.py --write
	$(MAKE) build
	$(BIN)/python fixtures/calibration/calibrate_kp_max.py --write
	$(MAKE) build

lint:
	cargo clippy --quiet -- -D warnings

clean:
	rm -rf $(VENV) target
