# Two commands do all set-up on a fresh Debian machine with Python 3.11:
#   make test   create .venv if missing (system library included), install, run the test suite
#   make run    create .venv if missing, build the default config: snakemake -j2 all
PYTHON ?= python3.11
VENV   := .venv
STAMP  := $(VENV)/.installed
JOBS   ?= 2

.PHONY: test run lint bench clean-results system-deps

test: $(STAMP)
	$(VENV)/bin/python -m pytest

run: $(STAMP)
	. $(VENV)/bin/activate && snakemake -j$(JOBS) all

lint: $(STAMP)
	. $(VENV)/bin/activate && snakemake --lint

bench: $(STAMP)
	$(VENV)/bin/python -m segfly.bench

# open3d links against libusb-1.0 at import time; install it when the loader cannot find it.
system-deps:
	@if ! ldconfig -p | grep -q 'libusb-1.0.so.0'; then \
	  echo "installing libusb-1.0-0 (needed by open3d)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -q && $$SUDO apt-get install -y -q libusb-1.0-0; \
	fi

$(STAMP): envs/requirements.txt pyproject.toml | system-deps
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --upgrade pip
	$(VENV)/bin/python -m pip install -q -r envs/requirements.txt
	$(VENV)/bin/python -m pip install -q --no-deps -e .
	touch $@

clean-results:
	rm -rf results logs benchmarks .snakemake/incomplete
