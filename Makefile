VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test test-slow demo lint typecheck check format bench results-learning clean \
	tasks-table report-screenshot gpu-check readme-numbers

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev,gym]'
	touch $(STAMP)

test: install
	$(PY) -m pytest -q

test-slow: install
	$(PY) -m pytest -q -m slow

# The whole workflow on a small default: pretrain a multimodal skill on multigoal, look at it,
# then measure its transfer to multigoal_single against training from scratch. Everything,
# checkpoints included, goes under runs/demo: the user's registry (./checkpoints) stays as it was.
DEMO := runs/demo
DEMO_REGISTRY := $(DEMO)/checkpoints
demo: install
	rm -rf $(DEMO)  # a fresh demo each time
	@start=$$(date +%s); set -e; \
	$(VENV)/bin/skilltransfer pretrain task=multigoal name=demo-multigoal registry=$(DEMO_REGISTRY) \
		hydra.run.dir=$(DEMO)/pretrain; \
	$(VENV)/bin/skilltransfer evaluate --from demo-multigoal registry=$(DEMO_REGISTRY) episodes=100 \
		hydra.run.dir=$(DEMO)/evaluate; \
	$(VENV)/bin/skilltransfer compare-transfer --from demo-multigoal registry=$(DEMO_REGISTRY) \
		task=multigoal_single seeds=3 steps=5000 eval.interval=500 hydra.run.dir=$(DEMO)/compare; \
	took=$$(( $$(date +%s) - start )); \
	echo "figure:      $(DEMO)/evaluate/trajectories.png"; \
	echo "report:      $(DEMO)/compare/report.html"; \
	echo "checkpoints: $(DEMO_REGISTRY) (skilltransfer checkpoints list registry=$(DEMO_REGISTRY))"; \
	echo "make demo took $$((took / 60)) min $$((took % 60)) s (wall clock)"

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: install
	$(VENV)/bin/mypy

# what CI runs: lint, the type check, then the tests
check: lint typecheck test

format: install
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: install
	$(PY) -m pip install -q -c constraints.txt -e '.[dev,bench]'
	$(PY) benchmarks/run.py $(BENCH_ARGS)

# SQL from scratch beside the SAC anchors (hours on 2 cores; see benchmarks/learning.py for
# --seeds/--steps/--tasks and extra overrides). Writes docs/results/learning/.
results-learning: install
	$(PY) benchmarks/learning.py $(LEARNING_ARGS)

# The reference and fast agents held equal on the GPU, training speed there and the update's
# share of it (CUDA when available, else a smaller CPU run); writes docs/performance.md's GPU table.
gpu-check: install
	$(PY) benchmarks/gpu_check.py $(GPU_CHECK_ARGS)

# README's demo numbers from a fresh `make demo` (its output kept in runs/demo/demo.log).
readme-numbers: install
	mkdir -p $(dir $(DEMO))  # a fresh clone has no runs/ for the log yet
	bash -o pipefail -c '$(MAKE) --no-print-directory demo 2>&1 | tee $(DEMO).log'
	mv $(DEMO).log $(DEMO)/demo.log
	$(PY) benchmarks/readme_numbers.py

# `skilltransfer tasks` reads this table instead of building ~60 environments (tests check it).
tasks-table: install
	$(PY) -m skilltransfer.commands.tasks --write-table

# The transfer report as a browser shows it (headless Chromium: apt-get install chromium).
REPORT ?= $(DEMO)/compare/report.html
report-screenshot: install
	$(PY) -m skilltransfer.report.browser $(REPORT) docs/img/demo_report.png

clean:
	rm -rf $(VENV) runs outputs
