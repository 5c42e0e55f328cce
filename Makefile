# impactobs: `make demo` runs the main job, `make test` runs every test.
# Both do their own set-up (system packages when root, Python venv).

CARGO ?= cargo
PY := .venv/bin/python
OUT := out
TARGET := $(or $(CARGO_TARGET_DIR),target)
BIN := $(TARGET)/release/impactobs

.PHONY: all setup build demo docs test test-rust test-python python-package bench bench-lcm clean

all: build

setup: .venv/.setup-done

.venv/.setup-done: scripts/setup.sh scripts/requirements.txt
	scripts/setup.sh
	touch $@

build: setup
	# One build for everything, the FMU library included: it links only the
	# core (the LMI design and OpenBLAS live in impactobs-design), and the
	# root Cargo.toml strips its debug info (it ships to other machines).
	$(CARGO) build --release --workspace

# The main job: the virtual chapter-7 experiment as an fmpy co-simulation
# (plant FMU -> sensor noise -> one observer FMU per kind).
demo: build
	$(BIN) fmu --out $(OUT)/fmu
	$(PY) scripts/demo_fmpy.py --fmu-dir $(OUT)/fmu --out $(OUT)/demo-fmu

test: test-rust test-python

test-rust: build
	$(CARGO) test --release --workspace

# The Python module `import impactobs` (python/, PyO3 + maturin, abi3):
# build the wheel and install it into the venv.
python-package: build
	$(PY) -m maturin build --release -m python/Cargo.toml --compatibility linux --out $(TARGET)/wheels
	$(PY) -m pip install -q --force-reinstall --no-deps $(TARGET)/wheels/impactobs-*-abi3-*.whl

# pytest exits 5 when it collects nothing; that is not a failure here.
test-python: build python-package
	@if find tests -name 'test_*.py' | grep -q .; then \
		$(PY) -m pytest -q tests; rc=$$?; \
		if [ $$rc -eq 5 ]; then echo "pytest: no tests collected"; exit 0; fi; exit $$rc; \
	else echo "pytest: no Python tests yet"; fi

# The user guide (mdBook, docs/ -> out/book) and the API docs; mdBook is
# installed into .tools/ by cargo on first use (crates.io, pinned).
MDBOOK_VERSION := 0.5.4
MDBOOK := .tools/bin/mdbook

$(MDBOOK):
	$(CARGO) install mdbook --version $(MDBOOK_VERSION) --locked --root .tools

docs: setup $(MDBOOK)
	$(MDBOOK) build docs
	RUSTDOCFLAGS="-D warnings" $(CARGO) doc --workspace --no-deps

bench: build
	$(CARGO) bench --workspace

# LCM end-to-end latency at 20 kHz against a C-only echo, in a private
# network namespace (root); real-time priority when chrt allows it.
bench-lcm: build
	IMPACTOBS_LCM_BENCH_RT=20 $(CARGO) bench -p impactobs-lcm --bench latency

clean:
	$(CARGO) clean
	rm -rf $(OUT)
