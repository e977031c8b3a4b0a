# One place for the project's commands. Every target sets up what it needs on a fresh
# machine: a virtual environment in .venv with the CPU build of torch (constraints-cpu.txt).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test test-slow test-all test-install test-benchmarl lint docs docs-build train bench bench-mpe clean

$(STAMP): pyproject.toml constraints-cpu.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints-cpu.txt -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m mypy

# `test` is the everyday suite (under 10 minutes on 2 cores beside a training run);
# `test-slow` holds the cases marked slow (kill-and-resume bit identity, Ray, the tutorial, every
# committed table rebuilt byte for byte, RLlib) and the BenchMARL/TorchRL tests in their own
# environment (about 2 minutes to create); CI runs both (`test-all`, .ci/run).
test: lint docs-build
	$(PY) -m pytest -m "not slow"

test-slow: $(STAMP)
	$(PY) -m pytest -m slow
	$(MAKE) test-benchmarl

test-all: test test-slow test-install

# The package as a user gets it: built and installed NOT editable into a fresh environment, and
# run from a folder outside the checkout, so a module or data file the package needs but does not
# ship fails here (the editable install of .venv would find it in the checkout). A 4-mission
# training, its evaluation, and an experiment's plan; the channel map comes from the checkout's
# cache (logs/ckm, built by the suite) so that this checks the install, not the Kriging.
VENV_INSTALL ?= .venv-install
test-install:
	rm -rf $(VENV_INSTALL)
	python3 -m venv $(VENV_INSTALL)
	$(VENV_INSTALL)/bin/python -m pip install --quiet --upgrade pip
	$(VENV_INSTALL)/bin/python -m pip install --quiet -c constraints-cpu.txt .
	@set -e; bin=$(CURDIR)/$(VENV_INSTALL)/bin; out=$$(mktemp -d); cd $$out; \
	  ckm="--set ckm.cache_dir=$(CURDIR)/logs/ckm"; \
	  $$bin/sagin-train --profile quick --episodes 4 --eval-every 4 --eval-episodes 1 \
	    --logdir runs --no-progress $$ckm; \
	  run=$$(ls -d runs/*/); \
	  $$bin/sagin-eval $$run --episodes 1 --no-plots --out eval $$ckm; \
	  test -s eval/evaluation.csv; \
	  $$bin/sagin-experiments compare --profile quick --seeds 2 --dry-run --root plan; \
	  $$bin/python -c "import sagin; assert 'site-packages' in sagin.__file__, sagin.__file__"; \
	  echo "test-install: the installed package trained, evaluated and planned in $$out"

# The documentation site (mkdocs.yml): `docs` serves it on http://127.0.0.1:8000 and rebuilds it
# on every edit; `docs-build` builds it into site/ with warnings as errors (broken links and
# anchors, pages outside the nav, docstrings that do not render), which `make test` runs.
# NO_MKDOCS_2_WARNING: mkdocs-material prints a notice about its successor on every build.
DOCS_ENV := NO_MKDOCS_2_WARNING=1
docs: $(STAMP)
	$(DOCS_ENV) $(PY) -m mkdocs serve

docs-build: $(STAMP)
	$(DOCS_ENV) $(PY) -m mkdocs build --strict

# BenchMARL needs torchrl < 0.12 and [dev] has torchrl 0.15, so its test (and TorchRL's, on
# that older torchrl) runs in a second environment of its own.
VENV_BM ?= .venv-benchmarl
STAMP_BM := $(VENV_BM)/.installed

$(STAMP_BM): pyproject.toml constraints-cpu.txt
	python3 -m venv $(VENV_BM)
	$(VENV_BM)/bin/python -m pip install --quiet --upgrade pip
	$(VENV_BM)/bin/python -m pip install --quiet -c constraints-cpu.txt -e ".[benchmarl,mpe]" \
		pytest pytest-timeout hypothesis
	touch $(STAMP_BM)

test-benchmarl: $(STAMP_BM)
	$(VENV_BM)/bin/python -m pytest -q tests/test_benchmarl.py tests/test_torchrl.py

# MPE simple_spread side by side (benchmarks/mpe_spread.py, docs/pettingzoo.md): our MAPPO,
# SuperSuit + SB3 PPO (the [mpe-bench] extra) and BenchMARL's MAPPO (its own environment);
# 3 seeds each, written to results/mpe/.
bench-mpe: $(STAMP) $(STAMP_BM)
	$(PY) -m pip install --quiet -c constraints-cpu.txt -e ".[mpe-bench]"
	$(PY) benchmarks/mpe_spread.py

train: $(STAMP)
	$(PY) train.py

bench: $(STAMP)
	$(PY) benchmarks/report.py

clean:
	rm -rf $(VENV) $(VENV_BM) $(VENV_INSTALL) .pytest_cache .ruff_cache .mypy_cache site
