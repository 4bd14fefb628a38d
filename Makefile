# rank3dgan: `make demo` and `make test` set everything up themselves.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup browser demo demo-train test lint bench compare clean

setup: $(STAMP)

# Torch first and pinned, so nothing else pulls a multi-GB CUDA build.
$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[test,viewer]'
	touch $(STAMP)

demo: setup
	$(PY) -m rank3dgan.demo

# Remake the shipped body-weight-cpu from scratch: its card's anny-body-lite data, its preset
# (~4 min on a quiet 2-core machine) and a weight sweep, all under out/demo-train/. STEPS=200 for a quick try.
demo-train: setup
	$(PY) -m rank3dgan.demo --train $(if $(STEPS),--steps $(STEPS))

# Debian's Chromium for the viewer's browser test (tests/viewer/test_browser.py, skipped without
# it): installed only when /usr/bin/chromium is missing and apt-get is there; never fails the build.
browser:
	@if [ ! -x /usr/bin/chromium ] && command -v apt-get >/dev/null 2>&1; then \
	  sudo=$$([ "$$(id -u)" = 0 ] || echo sudo -n); \
	  echo "browser: installing Debian's chromium and chromium-driver"; \
	  { $$sudo apt-get install -y -qq chromium chromium-driver >/dev/null 2>&1 || \
	    { $$sudo apt-get update -qq >/dev/null 2>&1 && \
	      $$sudo apt-get install -y -qq chromium chromium-driver >/dev/null 2>&1; }; } || \
	  echo "browser: could not install chromium; the browser test will be skipped"; \
	fi

test: setup browser
	$(VENV)/bin/ruff format --check src tests benchmarks
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/pytest

lint: setup
	$(VENV)/bin/ruff format src tests benchmarks
	$(VENV)/bin/ruff check --fix src tests benchmarks

bench: setup
	$(PY) benchmarks/charts.py --quick

# benchmarks/results/compare.md remade: prepares the datasets and trains every comparison
# system that is missing (hours on 2 cores from nothing; what exists is reused), evaluates all.
compare: setup
	$(PY) benchmarks/compare_all.py $(if $(DATASETS),--datasets $(DATASETS))

clean:
	rm -rf $(VENV) out build *.egg-info src/*.egg-info
