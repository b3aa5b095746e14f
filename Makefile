# Two commands do all set-up on a fresh Debian machine with Python 3.11:
#   make test   create .venv if missing (system library included), install, run the test suite
#               (the environment includes the Firefly extra, envs/firefly.txt: PyTorch's CPU build,
#               and the test-only pins, envs/test.txt: Hugging Face datasets, pytest-xdist), on TEST_WORKERS
#               processes (how long it takes: docs/performance.md)
#   make test-fast  the same less the @pytest.mark.slow tests: end-to-end builds, plans of many targets (CI runs `make test`)
#   make run    create .venv if missing, build the default config: snakemake -j2 all
#   make lint   ruff check, ruff format --check, snakefmt --check, snakemake --lint, lint-imports (the layers
#               and the truth boundary); pyproject.toml configures them
#   make config-docs  write config/README.md from the schemas
#   make perf-docs    write docs/performance.md from the bench records (benchmarks/history/*.jsonl)
#   make docs   build the handbook (MkDocs, strict: a broken link or a missing page fails) into site/
PYTHON ?= python3.11
VENV   := .venv
STAMP  := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test
JOBS   ?= 2
# pytest-xdist workers of `make test` (each build fixture's tests stay on one worker: tests/conftest.py)
TEST_WORKERS ?= 2
PYTEST := $(VENV)/bin/python -m pytest -n $(TEST_WORKERS) --dist loadgroup

.PHONY: test test-fast run lint docs bench config-docs perf-docs clean-results system-deps

test: $(TEST_STAMP)
	$(PYTEST) --durations=15

test-fast: $(TEST_STAMP)
	$(PYTEST) -m "not slow" --durations=10

run: $(STAMP)
	. $(VENV)/bin/activate && snakemake -j$(JOBS) all

# ruff (lint, then the format check), snakefmt's check of the rules, Snakemake's own lint, the import contracts;
# CI runs it after the tests.
lint: $(TEST_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/snakefmt --check .
	. $(VENV)/bin/activate && snakemake --lint
	$(VENV)/bin/lint-imports
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --quiet

docs: $(TEST_STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict

bench: $(STAMP)
	$(VENV)/bin/python -m segfly.bench.run

# config/README.md from the schemas (a test holds the two equal)
config-docs: $(STAMP)
	$(VENV)/bin/python -m segfly.project.config_reference

# docs/performance.md from the latest bench records (a test holds the two equal)
perf-docs: $(STAMP)
	$(VENV)/bin/python -m segfly.bench.records

# System packages: libusb-1.0 (open3d links against it at import time) and, where Debian's
# Python lacks it, the venv module. Installed only when missing.
system-deps:
	@missing=""; \
	/sbin/ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || missing="$$missing libusb-1.0-0"; \
	$(PYTHON) -c 'import ensurepip, venv' 2>/dev/null || missing="$$missing python3-venv"; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -q && $$SUDO apt-get install -y -q $$missing; \
	fi

$(STAMP): envs/requirements.txt envs/firefly.txt pyproject.toml | system-deps
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --upgrade pip
	$(VENV)/bin/python -m pip install -q -r envs/firefly.txt
	$(VENV)/bin/python -m pip install -q --no-deps -e .
	touch $@

$(TEST_STAMP): $(STAMP) envs/test.txt
	$(VENV)/bin/python -m pip install -q -r envs/test.txt
	touch $@

# the bench records (benchmarks/history/) stay: they are tracked
clean-results:
	rm -rf results logs .snakemake/incomplete
	find benchmarks -mindepth 1 -maxdepth 1 ! -name history -exec rm -rf {} + 2>/dev/null || true
