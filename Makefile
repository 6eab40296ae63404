# oymb: `make test` installs, lints and tests (and runs the smoke pipeline);
# `make reproduce` rebuilds every figure and table of the paper into data/.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# what each notebook's outputs depend on: training code decides results (its list, from the
# imports of oymb/trainer.py, is what the results' fingerprint hashes), analysis code only tables and figures
TRAINING_SOURCES := $(shell $(PYTHON) oymb/provenance.py)
ANALYSIS_SOURCES := oymb/report.py oymb/stats.py oymb/plots.py oymb/paper.py oymb/result_files.py
TASKS := lunarlander mountaincar robo-easy robo-medium robo-hard
PAPERMILL = $(PY) -m papermill --no-progress-bar --log-output -k python3
# the smoke pipeline: every notebook, a few short episodes
SMOKE_TASK_ARGS := -p runs 2 -p episodes 3
SMOKE_FIGURE1_ARGS := -p episodes 6 -p draws 20 -y "schedule_starts: [0, 2, 4]"
SMOKE_SB3_ARGS := -p n_bits 4 -p timesteps 300 -p seeds 2

.PHONY: setup test lint pytest smoke reproduce study bench clean-smoke
.DELETE_ON_ERROR:

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

setup: $(STAMP)

lint: setup
	$(VENV)/bin/ruff check oymb tests notebooks benchmarks

pytest: setup
	$(PY) -m pytest -q

test: lint pytest
	$(MAKE) smoke

bench: setup
	$(PY) benchmarks/bench_lunarlander.py

# pipeline(ROOT, TASK_ARGS, FIGURE1_ARGS, SB3_ARGS): the rules that build ROOT/{notebooks,results,figures,tables}
define pipeline
$(1)/notebooks/task-%.ipynb: notebooks/task.ipynb $(TRAINING_SOURCES) | $(STAMP)
	mkdir -p $(1)/notebooks $(1)/results $(1)/figures
	$(PAPERMILL) $$< $$@ -p task $$* -p root $(1) $(2)

$(1)/notebooks/figure1.ipynb: notebooks/figure1.ipynb $(TRAINING_SOURCES) oymb/diagnostics.py \
		$(ANALYSIS_SOURCES) | $(STAMP)
	mkdir -p $(1)/notebooks $(1)/results $(1)/figures
	$(PAPERMILL) $$< $$@ -p root $(1) $(3)

$(1)/notebooks/robo.ipynb: notebooks/robo.ipynb oymb/robo.py $(ANALYSIS_SOURCES) | $(STAMP)
	mkdir -p $(1)/notebooks $(1)/figures $(1)/tables
	$(PAPERMILL) $$< $$@ -p root $(1)

$(1)/notebooks/report.ipynb: notebooks/report.ipynb $(foreach t,$(TASKS),$(1)/notebooks/task-$(t).ipynb) \
		$(ANALYSIS_SOURCES) | $(STAMP)
	mkdir -p $(1)/notebooks $(1)/figures $(1)/tables
	$(PAPERMILL) $$< $$@ -p root $(1)

# SB3's DQN with HerReplayBuffer against OYMBReplayBuffer (README.md, "OYMB in Stable-Baselines3")
$(1)/notebooks/sb3.ipynb: notebooks/sb3.ipynb oymb/sb3.py oymb/schedules.py oymb/stats.py oymb/report.py \
		oymb/result_files.py oymb/sb3_plots.py | $(STAMP)
	mkdir -p $(1)/notebooks $(1)/results $(1)/figures $(1)/tables
	$(PAPERMILL) $$< $$@ -p root $(1) $(4)

$(1)/all: $(foreach t,$(TASKS),$(1)/notebooks/task-$(t).ipynb) $(1)/notebooks/figure1.ipynb \
	$(1)/notebooks/robo.ipynb $(1)/notebooks/report.ipynb $(1)/notebooks/sb3.ipynb
endef

# extra papermill arguments for the paper-scale task and Figure 1 notebooks, e.g.
# "-p checkpoint_every 60"
DATA_TASK_ARGS ?=
$(eval $(call pipeline,data,$(DATA_TASK_ARGS),$(DATA_TASK_ARGS)))
$(eval $(call pipeline,build/smoke,$(SMOKE_TASK_ARGS),$(SMOKE_FIGURE1_ARGS),$(SMOKE_SB3_ARGS)))

reproduce: data/all
smoke: build/smoke/all build/smoke/notebooks/study.ipynb

# studies beyond the paper (README, "Running a study on a cluster"): every cell of a study
# file, run on Ray (a second run reuses every finished cell and job), then its notebook
STUDY_ARGS ?= --chunk-runs 20
build/smoke/study/.done: studies/smoke.toml $(TRAINING_SOURCES) oymb/study.py | $(STAMP)
	$(PY) -m oymb study $< --out build/smoke/study --chunk-runs 2
	touch $@

build/smoke/notebooks/study.ipynb: notebooks/study.ipynb build/smoke/study/.done oymb/study_report.py \
		$(ANALYSIS_SOURCES) | $(STAMP)
	mkdir -p build/smoke/notebooks
	$(PAPERMILL) $< $@ -p root build/smoke -p study studies/smoke.toml -p out build/smoke/study

study: | $(STAMP)
	$(PY) -m oymb study studies/beyond.toml --out data/study $(STUDY_ARGS)
	$(MAKE) data/notebooks/study.ipynb

data/notebooks/study.ipynb: notebooks/study.ipynb studies/beyond.toml oymb/study_report.py \
		$(ANALYSIS_SOURCES) | $(STAMP)
	mkdir -p data/notebooks
	$(PAPERMILL) $< $@ -p root data -p study studies/beyond.toml -p out data/study

.PHONY: data/all build/smoke/all

clean-smoke:
	rm -rf build/smoke
