# fgmcal: two commands on a fresh Debian 12 machine.
#   make demo   simulate a Phase 1X week, process it and draw its figures (the main job)
#   make test   the test suite (Rust and Python readers)
# Each target installs what is missing first: Debian packages (idempotently) and,
# for the tests, a Python venv kept outside the tree, keyed by the requirements.

SHELL := /bin/bash
CARGO ?= cargo
APT_PKGS := libhdf5-dev libnetcdf-dev netcdf-bin pkg-config python3-venv time
# The browser the report test and the report screenshots drive (tests/e2e/browser.py).
E2E_APT_PKGS := chromium chromium-driver
REQ := tests/python/requirements.txt
VENV ?= $(HOME)/.cache/fgmcal/venv-$(shell sha256sum $(REQ) 2>/dev/null | cut -c1-12)
PY := $(VENV)/bin/python
DEMO_DIR ?= build/demo
# Cargo's output directory (CARGO_TARGET_DIR where set, as cargo itself does).
TARGET_DIR := $(or $(CARGO_TARGET_DIR),target)
BIN := $(TARGET_DIR)/release/fgmcal

.PHONY: all deps deps-browser venv build release lint test test-bin test-rust test-python test-e2e demo testdata clean bench-cdf bench bench-incremental bench-incremental-year accuracy test-fuzz fuzz-build test-slurm bench-cluster report-screenshots

all: build

deps:
	@missing=""; for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

deps-browser:
	@missing=""; for p in $(E2E_APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

venv: $(VENV)/.stamp
$(VENV)/.stamp: $(REQ) | deps
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r $(REQ)
	touch $@

build: deps
	$(CARGO) build

release: deps
	$(CARGO) build --release

lint: deps
	$(CARGO) fmt --all -- --check
	# e2e named too: --all-targets leaves out a test target with `test = false`.
	$(CARGO) clippy --all-targets --test e2e -- -D warnings

test-rust: deps venv
	FGMCAL_PYTHON=$(PY) $(CARGO) test

# The slow end-to-end suites (Cargo.toml: test = false): the bad-input corpus, the
# kill-and-resume runs, the no-op rerun and the determinism runs, about 5 min; then the
# run report in headless Chromium after a reprocess of the test archive with one orbit
# spoiled (tests/e2e, under a minute). CI runs them after `make test`.
test-e2e: deps venv test-bin deps-browser
	FGMCAL_PYTHON=$(PY) $(CARGO) test --test e2e
	FGMCAL_BIN=$(abspath $(TEST_BIN)) $(PY) -m pytest -q tests/e2e

# The binary the tests drive: the one `cargo test` builds (dev profile, dependencies
# at opt-level 2), with the examples so that dev-dependency features unify as under
# `cargo test`. The Python, e2e and Slurm tests use it too, so that a clean CI
# compiles every dependency once (a release build compiled them all again).
TEST_BIN := $(TARGET_DIR)/debug/fgmcal
test-bin: deps
	$(CARGO) build --bins --examples

test-python: deps venv test-bin
	@if ls tests/python/test_*.py >/dev/null 2>&1; then \
	  FGMCAL_BIN=$(abspath $(TEST_BIN)) FGMCAL_CARGO=$(CARGO) $(PY) -m pytest -q tests/python; \
	else echo "no Python tests"; fi

test: lint test-rust test-python

demo: release
	rm -rf $(DEMO_DIR)
	$(BIN) simulate --out $(DEMO_DIR)/sim --phase 1x --start 2016-07-01 --days 7 --spacecraft mms1 --instruments afg,dfg --seed 1 --realism hard
	$(BIN) validate $(DEMO_DIR)/sim/l1 | tail -n 1
	$(BIN) reprocess --l1 $(DEMO_DIR)/sim/l1 --out $(DEMO_DIR)/out
	@echo "products under $(DEMO_DIR)/out, simulated archive and truth under $(DEMO_DIR)/sim"
	@echo "figures (docs/figures.md):"
	$(BIN) plot week,temperature,epoch,tables --out $(DEMO_DIR)/out --l1 $(DEMO_DIR)/sim/l1 --truth $(DEMO_DIR)/sim --out-dir $(DEMO_DIR)/figures

# The committed test archive: mms1 AFG, 9 days (8 whole orbits) of 1x at 0.5/1 S/s.
testdata: release
	rm -rf testdata/sim1x
	$(BIN) simulate --out testdata/sim1x --phase 1x --start 2016-07-01 --days 9 --spacecraft mms1 --instruments afg --seed 479 --rate-slow 0.5 --rate-fast 1 --deflate 9 --realism hard
	$(BIN) validate testdata/sim1x/l1

# The test archive on a private single-node Slurm cluster (root, Debian 12): a
# cluster run compared byte for byte with `reprocess`, and the fault cases
# (scancel, SIGKILL, bad input, a lost node). Installs slurm and munge from Debian;
# scripts/test-slurm.sh, docs/cluster.md.
test-slurm: test-bin
	timeout 600 bash scripts/test-slurm.sh $(TEST_BIN)

# The mission's shape on the private one-node Slurm (root, Debian 12; not a test, not
# in CI): 8 instruments x 64 days at 1/2 S/s in both format sets on 8, 4, 2 and 1
# advertised CPUs, each run compared byte for byte with reprocess; 8 instruments x 8
# days at 8/16 S/s on 2 CPUs (the cost a vector); then the merge of 1 000, 10 000 and
# 115 000 simulated fragment records (scripts/bench-cluster.sh; figures in
# docs/cluster.md). About 1.5 h on the 2-core machine.
bench-cluster: release
	BENCH_CACHE=$(BENCH_CACHE) bash scripts/bench-cluster.sh $(BIN)

# The report's screenshots in docs/ (1600 and 800 px wide) from the demo's run
# (`make demo` first); scripts/report_screenshots.py.
report-screenshots: venv deps-browser
	$(PY) scripts/report_screenshots.py --max-height 2600 $(DEMO_DIR)/out/report/index.html docs/report-1600.png docs/report-800.png

clean:
	$(CARGO) clean
	rm -rf build

# CDF codec throughput beside cdflib on the same data, and one simulated L1 day
# (mms1 AFG, 8/16 S/s) read as CDF beside NetCDF-4 and beside cdflib (not a test).
BENCH_L1 := build/bench_cdf_l1
bench-cdf: release venv
	$(CARGO) run --release --example cdf_bench 1382400 6 build/bench_cdf.cdf
	$(PY) tests/python/bench_cdf_cdflib.py build/bench_cdf.cdf
	rm -rf $(BENCH_L1)
	$(BIN) simulate --out $(BENCH_L1)/sim --phase 1x --start 2016-07-02 --days 1 --spacecraft mms1 --instruments afg --seed 1
	$(CARGO) run --release --example cdf_l1_bench -- $(BENCH_L1)/sim/l1/mms1/afg/srvy/l1/2016/07/mms1_afg_srvy_l1_20160702_v1.0.0.nc $(BENCH_L1)/cdf 5
	$(PY) tests/python/bench_cdf_l1_cdflib.py $(BENCH_L1)/cdf/gzip1/mms1_afg_srvy_l1_20160702_v1.0.0.cdf 3

# Throughput and memory against real alternatives in one run: the nccopy and read
# floors, reprocess on 1 and 2 threads, the tables chain against the NumPy script,
# peak RSS for 7, 28 and 365 days; simulated archives cached under BENCH_CACHE (not a
# test; scripts/bench.sh, figures in docs/bench.md).
BENCH_CACHE ?= $(HOME)/.cache/fgmcal/bench
bench: release venv
	BENCH_CACHE=$(BENCH_CACHE) BENCH_PYTHON=$(PY) bash scripts/bench.sh $(BIN)

# A one-day update on a 4-week archive against the full reprocess (docs/bench.md).
bench-incremental: release venv
	BENCH_CACHE=$(BENCH_CACHE) BENCH_PYTHON=$(PY) bash scripts/bench_incremental.sh $(BIN) 28

# The same on a simulated year, sampled at 2/4 S/s to fit a disk (about 25 GB of
# products; docs/bench.md says why the lower rate only raises the ratio).
bench-incremental-year: release venv
	BENCH_CACHE=$(BENCH_CACHE) BENCH_PYTHON=$(PY) BENCH_WORK=build/bench-incremental-year \
	  BENCH_SIM_ARGS="--rate-slow 2 --rate-fast 4" bash scripts/bench_incremental.sh $(BIN) 365

# Final tables against truth for all 8 instruments on simulated 1x and 1a weeks (not a test).
accuracy: release
	$(CARGO) run --release --example accuracy_week -- 1x 7 1 2 build/accuracy-1x
	$(CARGO) run --release --example accuracy_week -- 1a 7 1 2 build/accuracy-1a

# Fuzzing (not a test, not in CI): each target of fuzz/ for FUZZ_SECONDS (60 by
# default) on one core, new inputs kept in fuzz/corpus/, crashes in fuzz/artifacts/.
# The machine's stable toolchain with RUSTC_BOOTSTRAP=1 lets cargo-fuzz pass its -Z
# flags (AddressSanitizer); `FUZZ_SANITIZER=none` builds without it. See docs/reliability.md.
FUZZ_SECONDS ?= 60
FUZZ_SANITIZER ?= address
FUZZ_TARGETS := cdf_read l1_cdf table_csv prior_csv provenance_json l1_validate
FUZZ := RUSTC_BOOTSTRAP=1 $(CARGO) fuzz

fuzz-build: deps
	@command -v cargo-fuzz >/dev/null || $(CARGO) install cargo-fuzz --locked
	$(FUZZ) build -O -s $(FUZZ_SANITIZER)

# The built targets are run directly (`cargo fuzz run` would check the build again
# before each target).
FUZZ_BIN = fuzz/target/$(shell rustc -vV | sed -n 's/^host: //p')/release

test-fuzz: fuzz-build
	@set -e; for t in $(FUZZ_TARGETS); do \
	  mkdir -p fuzz/corpus/$$t fuzz/artifacts/$$t; \
	  echo "== $$t: $(FUZZ_SECONDS) s"; \
	  $(FUZZ_BIN)/$$t -artifact_prefix=fuzz/artifacts/$$t/ -max_total_time=$(FUZZ_SECONDS) \
	    -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 fuzz/corpus/$$t fuzz/seeds/$$t; \
	done
