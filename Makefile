# oymb: `make test` installs, lints and tests (and runs the smoke pipeline);
# `make reproduce` rebuilds every figure and table of the paper into data/.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# the float kernels every process make starts runs on, fixed before it loads anything (oymb/kernels.py;
# OYMB_KERNELS=native make ... runs unpinned, and its results say so)
$(shell $(PYTHON) oymb/kernels.py build/kernels.mk)
include build/kernels.mk

# what each notebook's outputs depend on: training code decides results, analysis code only tables
# and figures. A code file (build/code/NAME.txt, oymb/experiments/provenance.py) lists the code of
# a lockstep job of some variants, as the results' fingerprint hashes it: the trainer's sources,
# those variants' samplers and their registry entries (not the registry's whole file), so adding
# or changing a sampler reruns only the jobs that train it. oymb/experiments/studies.py writes
# them all, each rewritten only when it changes, with the studies' rules: build/studies.mk, which
# make remakes (then reads itself again) only when a study file, a notebook or a source of the
# package is newer, so that the sub-makes of a study target cost no Python start at all.
STUDY_RULES_READS := $(wildcard studies/*.toml notebooks/*.ipynb oymb/*.py oymb/*/*.py oymb/*/*/*.py \
	oymb/*/*/*/*.py)
build/studies.mk: $(STUDY_RULES_READS)
	@$(PYTHON) oymb/experiments/studies.py rules $@ >/dev/null
	@touch -r "$$(ls -t $^ | head -n 1)" $@  # as new as what it read, even one dated ahead of the clock
build/code/%.txt: | build/studies.mk  # one removed by hand
	@$(PYTHON) oymb/experiments/studies.py rules build/studies.mk >/dev/null
TRAINING_SOURCES := build/code/lockstep-paper.txt
ALL_TRAINING_SOURCES := build/code/lockstep-all.txt
PAPER_ENTRIES := build/code/entries-paper.txt
ANALYSIS_SOURCES := oymb/analysis/report.py oymb/analysis/stats.py oymb/analysis/plots.py \
	oymb/analysis/paper.py oymb/experiments/result_files.py oymb/core/registry.py
TASKS := lunarlander mountaincar robo-easy robo-medium robo-hard
PAPERMILL = $(PY) -m papermill --no-progress-bar --log-output -k python3
# the smoke pipeline: every notebook, a few short episodes
SMOKE_TASK_ARGS := -p runs 2 -p episodes 3
SMOKE_FIGURE1_ARGS := -p episodes 6 -p draws 20 -y "schedule_starts: [0, 2, 4]"
# the smoke sb3 notebook renders the SB3 cell of studies/smoke.toml, trained by the smoke study
# first (tests/test_make.py empties SMOKE_SB3_AFTER: it runs the notebook jobs alone)
SMOKE_SB3_ARGS := -p study studies/smoke.toml -p out build/smoke/study
SMOKE_SB3_CELLS := study/S-sb3-bitflip-4
SMOKE_SB3_AFTER ?= build/smoke/study/.done
# the code a Stable-Baselines3 run uses (what an SB3 job's fingerprint hashes)
SB3_SOURCES := oymb/integrations/sb3.py oymb/integrations/sb3_pools.py oymb/core/schedules.py \
	oymb/core/checks.py oymb/core/box.py oymb/core/registry.py oymb/experiments/sb3_runner.py oymb/kernels.py \
	oymb/envs/tasks.py oymb/envs/bitflip.py oymb/envs/goal_envs.py oymb/envs/robo.py

.PHONY: setup test lint pytest smoke reproduce findings bench clean-smoke
.DELETE_ON_ERROR:

# torch through pip, which reads this machine's pip settings (here a CPU build on disk, where uv
# would download a CUDA build of several GB), then the rest through uv, which downloads in
# parallel and keeps the torch it finds: the versions pip alone would install (but one package
# left out: pyproject.toml, [tool.uv]; uninstalled from a .venv made before) in a fraction of the
# time. No byte-compiling: see PYTHONPYCACHEPREFIX below.
UV := uv==0.13.15
# pyproject(EXPRESSION): EXPRESSION of pyproject.toml's contents p, at recipe time
pyproject = $$($(PY) -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb')); print(*$(1))")
TORCH = $(call pyproject,[next(d for d in p['project']['dependencies'] if d.startswith('torch=='))])
LEFT_OUT = $(call pyproject,p['tool']['uv']['exclude-dependencies'])
$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --no-compile $(UV) "$(TORCH)"
	$(VENV)/bin/uv pip install --quiet --python $(PY) -e '.[dev]'
	$(VENV)/bin/uv pip uninstall --quiet --python $(PY) $(LEFT_OUT)
	touch $@

# the Python processes of make's recipes cache each module's bytecode under .venv/ when they
# first import it, whatever PYTHONDONTWRITEBYTECODE says (it is set here): one compile per module
# for every later process, of the few thousand modules anything imports (compiling all 17,000
# files of the install cost more), and nothing written beside the sources
export PYTHONPYCACHEPREFIX := $(abspath $(VENV))/pycache
export PYTHONDONTWRITEBYTECODE :=

setup: $(STAMP)

lint: setup
	$(VENV)/bin/ruff check oymb tests notebooks benchmarks

pytest: setup
	$(PY) -m pytest -q -n 2 --dist loadgroup --no-loadscope-reorder --durations=10

# the tests and the smoke pipeline side by side: both wait on subprocesses and Ray for much of
# their time, so together on 2 cores they take little longer than the tests alone
test: lint
	$(MAKE) -j2 --output-sync=target pytest smoke

# every benchmark prints its goal as met or NOT met; bench_kernels and bench_gemm fail (exit 1)
# when a worker does not run the kernels it is named for. bench_gemm needs numba (the bench extra).
BENCH_EXTRA = $(call pyproject,p['project']['optional-dependencies']['bench'])
bench: setup
	$(VENV)/bin/uv pip install --quiet --python $(PY) $(BENCH_EXTRA)
	$(PY) benchmarks/bench_lunarlander.py
	$(PY) benchmarks/bench_step.py
	$(PY) benchmarks/bench_samplers.py
	$(PY) benchmarks/bench_sb3_sample.py
	$(PY) benchmarks/bench_kernels.py
	$(PY) benchmarks/bench_sb3_import.py
	$(PY) benchmarks/bench_diagnostics.py
	$(PY) benchmarks/bench_targets.py
	$(PY) benchmarks/bench_gemm.py

# Notebook jobs are decided by content, not by file times (docs/design.md, "Make and results"):
# job(ROOT, NAME, NOTEBOOK, SOURCES, WRITES, PARAMETERS, AFTER) makes ROOT/notebooks/NAME.ipynb by
# running NOTEBOOK with PARAMETERS; it reads SOURCES and what the jobs AFTER wrote, and writes
# WRITES (paths under ROOT). Its target depends only on stamps: oymb/experiments/freshness.py
# dates ROOT/.make/NAME.stale 1970 while ROOT/.make/NAME.json, the record of what made its outputs,
# matches the files as they are (else now, saying why in one line), and the job reruns when its
# stamp or the stamp of a job it reads from is new.
FRESH := $(PYTHON) oymb/experiments/freshness.py
define job
$(1)/$(2).writes := $(5:%=$(1)/%)
$(1)/.make/$(2).stale: FORCE
	+@$(FRESH) check $$@ --inputs $(3) $(4) $(foreach j,$(7),$$($(1)/$(j).writes)) \
		--outputs $(1)/notebooks/$(2).ipynb $(5:%=$(1)/%) -- $(6)
$(1)/notebooks/$(2).ipynb: $(1)/.make/$(2).stale $(7:%=$(1)/.make/%.stale) \
		| $(7:%=$(1)/notebooks/%.ipynb) $(STAMP)
	mkdir -p $(1)/notebooks $(1)/results $(1)/figures $(1)/tables
	$(PAPERMILL) $(3) $$@ $(6)
	@$(FRESH) record $(1)/.make/$(2).stale
endef
FORCE:

# what each notebook writes (under its root) and, for the report, which jobs' results it reads
TASK_JOBS := $(TASKS:%=task-%)
FIGURE1_WRITES := results/figure1.csv results/figure1.json figures/figure1.png
ROBO_WRITES := figures/robo_maze.png tables/table1_lidar.csv tables/table1_lidar.md
REPORT_WRITES := figures/figure3_lunarlander.png figures/figure3_mountaincar.png \
	$(foreach t,easy medium hard,figures/figure4_robo-$(t).png) \
	$(foreach t,table2_hyperparameters results,tables/$(t).csv tables/$(t).md)
SB3_WRITES := figures/sb3_bitflip.png tables/sb3_bitflip.csv tables/sb3_bitflip.md
SB3_CELLS := $(foreach c,final future,study-sb3/sb3-bitflip-15-$(c))

# pipeline(ROOT, TASK_ARGS, FIGURE1_ARGS, SB3_ARGS, SB3_CELLS, SB3_AFTER): the jobs that build
# ROOT/{notebooks,results,figures,tables}; SB3_CELLS are the folders (under ROOT) of the SB3
# study cells the sb3 notebook trains (as a study: finished jobs reused) and renders; its
# freshness check, and so the notebook, waits for SB3_AFTER (targets), which may write those cells
define pipeline
$(foreach t,$(TASKS),$(eval $(call job,$(1),task-$(t),notebooks/task.ipynb,$(TRAINING_SOURCES),\
	results/$(t).csv.gz results/$(t).json results/$(t).diagnostics.csv.gz,-p root $(1) -p task $(t) $(2))))
$(eval $(call job,$(1),figure1,notebooks/figure1.ipynb,$(TRAINING_SOURCES) oymb/analysis/diagnostics.py \
	$(ANALYSIS_SOURCES),$(FIGURE1_WRITES),-p root $(1) $(3)))
$(eval $(call job,$(1),robo,notebooks/robo.ipynb,oymb/envs/robo.py $(ANALYSIS_SOURCES),$(ROBO_WRITES),-p root $(1)))
$(eval $(call job,$(1),report,notebooks/report.ipynb,$(PAPER_ENTRIES) $(ANALYSIS_SOURCES),$(REPORT_WRITES),-p root $(1),$(TASK_JOBS)))
# SB3's DQN with HerReplayBuffer against OYMBReplayBuffer (README.md, "OYMB in Stable-Baselines3")
$(eval $(call job,$(1),sb3,notebooks/sb3.ipynb,$(SB3_SOURCES) $(PAPER_ENTRIES) oymb/experiments/study.py \
	oymb/experiments/jobs.py $(ANALYSIS_SOURCES) oymb/analysis/sb3_plots.py $(word 3,$(4)),\
	$(SB3_WRITES) $(foreach c,$(5),$(c)/$(notdir $(c)).csv.gz $(c)/$(notdir $(c)).json),-p root $(1) $(4)))
$(1)/.make/sb3.stale: | $(6)
$(1)/all: $(foreach j,$(TASK_JOBS) figure1 robo report sb3,$(1)/notebooks/$(j).ipynb)
endef

# extra papermill arguments for the paper-scale task and Figure 1 notebooks, e.g.
# "-p checkpoint_every 60"
DATA_TASK_ARGS ?=
DATA_SB3_ARGS := -p study studies/sb3.toml -p out data/study-sb3
$(eval $(call pipeline,data,$(DATA_TASK_ARGS),$(DATA_TASK_ARGS),$(DATA_SB3_ARGS),$(SB3_CELLS)))
$(eval $(call pipeline,build/smoke,$(SMOKE_TASK_ARGS),$(SMOKE_FIGURE1_ARGS),$(SMOKE_SB3_ARGS),$(SMOKE_SB3_CELLS),\
	$(SMOKE_SB3_AFTER)))

reproduce: data/all findings

# what the project knows (REPORT.md, "The answer"): data/tables/findings.{csv,md} from every
# study's verdict tables, REPORT.md's rendered tables and the study pages (docs/studies/), a job
# decided by content as the notebooks are: it reruns when a table, a study file, REPORT.md or its
# code changed (the pages are not in its record, since a new study's page first appears in the job:
# tests/test_report_text.py holds them to what the code writes)
FINDINGS_READS = $(filter-out data/tables/findings.csv,$(wildcard data/tables/*.csv)) $(wildcard studies/*.toml) \
	oymb/analysis/findings.py oymb/analysis/pages.py oymb/analysis/report.py oymb/analysis/why.py \
	oymb/analysis/confirm2.py oymb/experiments/studies.py oymb/experiments/study.py
data/.make/findings.stale: FORCE
	+@$(FRESH) check $@ --inputs $(FINDINGS_READS) --outputs data/tables/findings.csv data/tables/findings.md \
		REPORT.md --
data/tables/findings.csv: data/.make/findings.stale | $(STAMP)
	$(PY) -m oymb.analysis.findings --root data --render REPORT.md
	$(PY) -m oymb.analysis.pages --root data --out docs/studies
	@$(FRESH) record data/.make/findings.stale
findings: data/tables/findings.csv
smoke: build/smoke/all build/smoke/notebooks/study.ipynb build/smoke/fetch-cluster/.done

# studies beyond the paper (README, "Running a study on a cluster"): every cell of a study
# file, run on Ray (a second run reuses every finished cell and job), then its notebook
STUDY_ARGS ?= --chunk-runs 20
build/smoke/study/.done: studies/smoke.toml $(ALL_TRAINING_SOURCES) oymb/experiments/study.py \
		oymb/experiments/jobs.py oymb/experiments/sb3_runner.py oymb/integrations/sb3.py \
		oymb/core/schedules.py | $(STAMP)
	$(PY) -m oymb study $< --out build/smoke/study --chunk-runs 3
	touch $@

# the cluster file (FetchPush, 1M steps a seed) on a budget of a few hundred steps: its path works
SMOKE_FETCH_SET := --set runs=1 --set timesteps=300 \
	--set 'algo_kwargs={ buffer_size = 2000, batch_size = 64, learning_starts = 100, policy_kwargs = { net_arch = [32] } }'
build/smoke/fetch-cluster/.done: studies/fetch-cluster.toml oymb/experiments/study.py \
		oymb/experiments/jobs.py $(SB3_SOURCES) | $(STAMP)
	$(PY) -m oymb study $< --out build/smoke/fetch-cluster $(SMOKE_FETCH_SET)
	touch $@

build/smoke/notebooks/study.ipynb: notebooks/study.ipynb build/smoke/study/.done oymb/analysis/study_report.py \
		$(ANALYSIS_SOURCES) | $(STAMP)
	mkdir -p build/smoke/notebooks
	$(PAPERMILL) $< $@ -p root build/smoke -p study studies/smoke.toml -p out build/smoke/study

# every study with a [study] header in studies/ (docs/design.md, "Studies: one file"): `make
# <target>` runs its cells on Ray (a second run reuses every finished cell and job; a confirmatory
# study's record, --record, is checked and never retrained), then renders its notebook, a job as
# above whose reads and writes come from the study's header. build/studies.mk holds the rules,
# written from the headers by oymb/experiments/studies.py (above; rewritten only when they change);
# study_data(FOLDER) is what make reads of a study's cells, PAPER_RESULTS the paper-scale results.
study_data = $(sort $(wildcard $(1)/*/*.csv.gz $(1)/*/*.json))
PAPER_RESULTS := $(foreach t,$(TASKS),data/results/$(t).csv.gz data/results/$(t).json data/results/$(t).diagnostics.csv.gz)
include build/studies.mk

.PHONY: data/all build/smoke/all

clean-smoke:
	rm -rf build/smoke
