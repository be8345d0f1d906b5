# One command per developer task (in the spirit of pydantic-core's Makefile).
# Everything installs from nothing into .venv: `make test` and `make demo` work
# on a fresh machine with only Python 3.11, pip and a Rust toolchain.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.deps-stamp
LINT_STAMP := $(VENV)/.lint-stamp

.PHONY: venv build-dev build test test-rust test-python demo bench calibrate clean lint wheel wheel-check

# The dependency lists live in pyproject.toml only: REQS prints the requirements of the
# build system, the project and the named extras (read with tomllib, nothing is built).
REQS = $(BIN)/python -c 'import sys, tomllib; p = tomllib.load(open("pyproject.toml", "rb")); extras = p["project"]["optional-dependencies"]; print("\n".join(p["build-system"]["requires"] + p["project"]["dependencies"] + [r for x in sys.argv[1:] for r in extras[x]]))'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(REQS) test dask plot > $(VENV)/requirements.txt
	$(BIN)/pip install --quiet -r $(VENV)/requirements.txt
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
	$(BIN)/python fixtures/calibration/tune_friction_compensation.py --write
	$(MAKE) build

# The checks (`lint` extra of pyproject.toml): every one runs, the target fails if any failed.
PY_SOURCES := python tests benchmarks $(wildcard fixtures/*.py fixtures/*/*.py)

$(LINT_STAMP): $(STAMP)
	$(REQS) lint > $(VENV)/lint-requirements.txt
	$(BIN)/pip install --quiet -r $(VENV)/lint-requirements.txt
	touch $(LINT_STAMP)

lint: build $(LINT_STAMP)
	@status=0; \
	echo "== cargo fmt --check"; cargo fmt --check || status=1; \
	echo "== cargo clippy --all-targets --features python"; cargo clippy --quiet --all-targets --features python -- -D warnings || status=1; \
	echo "== ruff check"; $(BIN)/ruff check $(PY_SOURCES) || status=1; \
	echo "== ruff format --check"; $(BIN)/ruff format --check $(PY_SOURCES) || status=1; \
	echo "== basedpyright python"; $(BIN)/basedpyright python || status=1; \
	echo "== stubtest oga_rs._core"; $(BIN)/python -m mypy.stubtest --allowlist .stubtest-allowlist oga_rs._core || status=1; \
	exit $$status

clean:
	rm -rf $(VENV) target
