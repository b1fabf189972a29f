PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test test-hosts test-skew test-slow test-viewer soak lint bench experiment robot-experiment results results-data clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	$(PY) -m deploy.launcher sim --duration 60 --law sta --trajectory circle --summary out/summary.json --plots out/plots --live

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m pytest -q -n 2  # two workers (pytest-xdist): every test picks its own free ports

# Every network-namespace case (tests/hosts): multihost and secure across three network stacks,
# partitions, router restart. Needs root and iproute2; skips with the reason otherwise.
test-hosts: $(STAMP)
	$(PY) -m pytest -q -m '' tests/hosts  # -m '' lifts pyproject's -m 'not hosts'

# Clocks that disagree: wall-clock runs with one process's clock moved by libfaketime (~3 min).
test-skew: $(STAMP)
	$(PY) -m pytest -q -m skew tests/deploy/test_clock_skew.py

# The long runs: the whole sim stack on the wall clock under faults, the secure stack, the
# default offline precision experiment (~1.5 min).
test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

# One simulated hour of the sim profile under faults (bench/soak.toml), --summary and --record:
# flat memory, exact counters, restarts, a complete recording (bench/bench_soak.py; a few
# minutes on an idle 2-core machine). Not part of `make test`.
soak: $(STAMP)
	$(PY) bench/bench_soak.py

# A recording and a live run in a real viewer: the Lichtblick web app (DDR_VIEWER_DIR, else
# ../shared/viewer/lichtblick-web) in Debian's headless chromium, driven by puppeteer-core from
# npm; installs both when missing (chromium needs root), skips saying why without the app.
# Screenshots in out/viewer/.
VIEWER_NODE := tests/viewer/node_modules/puppeteer-core
test-viewer: $(STAMP)
	@command -v chromium >/dev/null || [ "$$(id -u)" != 0 ] || ! command -v apt-get >/dev/null || \
		{ apt-get update -q >/dev/null && apt-get install -y -q chromium >/dev/null; }
	@[ -d $(VIEWER_NODE) ] || ! command -v npm >/dev/null || \
		npm install --silent --no-save --no-audit --no-fund --prefix tests/viewer puppeteer-core@24
	$(PY) -m pytest -q -p no:xdist -m viewer tests/viewer

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

bench: $(STAMP)
	for b in bench/bench_*.py; do $(PY) $$b || exit 1; done

experiment: $(STAMP)
	$(PY) -m components.experiment.cli precision --json out/precision.json --plots out/plots

robot-experiment: $(STAMP)
	$(PY) -m components.experiment.cli robot --json out/robot.json --plots out/robot --seeds 2

# docs/RESULTS.md rendered from docs/results/RESULTS.in.md and the committed JSON of
# docs/results/ (reruns nothing: a second). results-data reruns the experiments behind it first,
# RESULTS_DATA of them (filters, precision, estimated and robot: minutes; add disturbance for the
# map, about five minutes more).
RESULTS_DATA ?= filters,precision,estimated,robot
results: $(STAMP)
	$(PY) -m components.experiment.results

results-data: $(STAMP)
	$(PY) -m components.experiment.results --regenerate $(RESULTS_DATA)

clean:
	rm -rf $(VENV) out .pytest_cache
