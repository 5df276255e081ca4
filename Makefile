# Two commands do all the set-up on a fresh machine:
#   make run   -- start the dashboard on the paper's scenario (http://127.0.0.1:8080)
#   make test  -- run every test (unit, physics, CLI and headless-Chromium browser tests)
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)

.PHONY: run test plan reproduce bench lint chromium clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	$(PY) -m dmc.warmup
	touch $@

run: $(STAMP)
	$(VENV)/bin/dmc-dashboard

plan: $(STAMP)
	$(VENV)/bin/dmc plan

reproduce: $(STAMP)
	$(VENV)/bin/dmc reproduce --out out/reproduce

bench: $(STAMP)
	$(PY) benchmarks/bench_plan.py

lint: $(STAMP)
	$(VENV)/bin/ruff check src app tests benchmarks assets
	$(VENV)/bin/ruff format --check src app tests benchmarks assets
	$(VENV)/bin/mypy

# Browser tests drive Debian's Chromium (Playwright cannot download browsers here).
chromium:
	@command -v /usr/bin/chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq chromium >/dev/null; \
	  else sudo apt-get update -qq && sudo apt-get install -y -qq chromium >/dev/null; fi; }

test: $(STAMP) chromium
	$(PY) -m pytest -q

clean:
	rm -rf $(VENV) out .pytest_cache
