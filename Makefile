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
# or changing a sampler reruns only the jobs that train it. Rewritten only when it changes.
code_file = $(shell $(PYTHON) oymb/experiments/provenance.py build/code/$(1).txt $(2))
TRAINING_SOURCES := $(call code_file,lockstep-paper,her oymb)
ALL_TRAINING_SOURCES := $(call code_file,lockstep-all,)
PAPER_ENTRIES := $(call code_file,entries-paper,--entries her oymb)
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

.PHONY: setup test lint pytest smoke reproduce study confirm fidelity zoo why-pilot why why-rule confirm-2 zoo-maze-pilot zoo-task-pilot zoo-continuing-pilot zoo-compare zoo-umaze bench clean-smoke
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
	$(PY) -m pytest -q -n 2 --dist loadfile --durations=10

# the tests and the smoke pipeline side by side: both wait on subprocesses and Ray for much of
# their time, so together on 2 cores they take little longer than the tests alone
test: lint
	$(MAKE) -j2 --output-sync=target pytest smoke

bench: setup
	$(PY) benchmarks/bench_lunarlander.py
	$(PY) benchmarks/bench_samplers.py
	$(PY) benchmarks/bench_sb3_sample.py
	$(PY) benchmarks/bench_kernels.py
	$(PY) benchmarks/bench_diagnostics.py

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

reproduce: data/all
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

study: | $(STAMP)
	$(PY) -m oymb study studies/beyond.toml --out data/study $(STUDY_ARGS)
	$(MAKE) data/notebooks/study.ipynb

# the confirmatory study (docs/design.md, "Confirmatory study"), registered before it ran: its record
# data/confirm, every cell of studies/confirm.toml, made once and never retrained (--record checks
# it is complete and unchanged, whatever code made it), then its notebook
confirm: | $(STAMP)
	$(PY) -m oymb study studies/confirm.toml --out data/confirm --record
	$(MAKE) data/notebooks/confirm.ipynb

# its notebook: the registered comparisons judged, and what is read beside them
CONFIRM_WRITES := $(foreach f,forest pairs profiles difficulty rivals goals,figures/confirm_$(f).png) \
	$(foreach t,verdicts aggregates learning difficulty batches goals fetch_steps,tables/confirm_$(t).csv tables/confirm_$(t).md)
$(eval $(call job,data,confirm,notebooks/confirm.ipynb,studies/confirm.toml $(call code_file,confirm,--study studies/confirm.toml) \
	oymb/analysis/confirm_report.py oymb/analysis/aggregates.py \
	oymb/analysis/study_report.py oymb/experiments/study.py oymb/envs/tasks.py oymb/envs/goal_envs.py \
	oymb/envs/robo.py $(ANALYSIS_SOURCES) $(sort $(wildcard data/confirm/*/*.csv.gz data/confirm/*/*.json)),\
	$(CONFIRM_WRITES),-p root data -p study studies/confirm.toml -p out data/confirm))

# exploratory: the paper's rule for relabelled successes at study scale (studies/fidelity.toml)
fidelity: | $(STAMP)
	$(PY) -m oymb study studies/fidelity.toml --out data/fidelity $(STUDY_ARGS)
	$(MAKE) data/notebooks/fidelity.ipynb

FIDELITY_WRITES := $(foreach f,forest lunarlander_definitions,figures/fidelity_$(f).png) \
	$(foreach t,verdicts epsilon_horizon lambda future time,tables/fidelity_$(t).csv tables/fidelity_$(t).md)
$(eval $(call job,data,fidelity,notebooks/study.ipynb,studies/fidelity.toml $(call code_file,fidelity,--study studies/fidelity.toml) \
	oymb/analysis/study_report.py \
	oymb/experiments/study.py $(ANALYSIS_SOURCES) \
	$(sort $(wildcard data/fidelity/*/*.csv.gz data/fidelity/*/*.json)),$(FIDELITY_WRITES),\
	-p root data -p study studies/fidelity.toml -p out data/fidelity -p prefix fidelity))

# exploratory: the why-study's pilot (studies/why-pilot.toml; docs/design.md, "When and why: the pilot"),
# the cost of a run and where both agents learn, measured before studies/why.toml fixes its cells
why-pilot: | $(STAMP)
	$(PY) -m oymb study studies/why-pilot.toml --out data/why-pilot $(STUDY_ARGS)
	$(MAKE) data/notebooks/why_pilot.ipynb

$(eval $(call job,data,why_pilot,notebooks/why_pilot.ipynb,studies/why-pilot.toml $(call code_file,why-pilot,--study studies/why-pilot.toml) \
	oymb/analysis/why.py oymb/analysis/confirm_report.py oymb/analysis/report.py oymb/experiments/result_files.py oymb/experiments/study.py \
	$(sort $(wildcard data/why-pilot/*/*.csv.gz data/why-pilot/*/*.json)),tables/why_pilot.csv tables/why_pilot.md,\
	-p root data -p study studies/why-pilot.toml -p out data/why-pilot))

# exploratory: when and why OYMB helps (studies/why.toml; docs/design.md, "When and why OYMB helps"):
# the crossing of agents and tasks, settings moved one at a time, MountainCar taken apart; its
# notebook also orders the gains of every committed cell, so it reads the other studies' cells too
why: | $(STAMP)
	$(PY) -m oymb study studies/why.toml --out data/why $(STUDY_ARGS)
	$(MAKE) data/notebooks/why.ipynb

# the second confirmatory study (docs/design.md, "Second confirmatory study"), registered before any
# of its jobs ran (run counts and cost from python -m oymb.analysis.confirm2): its record
# data/confirm-2, made once at the study file's commit and never retrained (--record, as for
# confirm), then its notebook
confirm-2: | $(STAMP)
	$(PY) -m oymb study studies/confirm-2.toml --out data/confirm-2 --record
	$(MAKE) data/notebooks/confirm_2.ipynb

CONFIRM_2_WRITES := figures/confirm_2_forest.png \
	$(foreach t,verdicts outcomes plan cost,tables/confirm_2_$(t).csv tables/confirm_2_$(t).md)
CONFIRM_2_READS := $(foreach s,confirm why why-rule zoo confirm-2,$(sort $(wildcard data/$(s)/*/*.csv.gz data/$(s)/*/*.json)))
$(eval $(call job,data,confirm_2,notebooks/confirm_2.ipynb,studies/confirm-2.toml studies/confirm.toml \
	studies/why.toml studies/why-rule.toml studies/zoo.toml $(call code_file,confirm-2,--study studies/confirm-2.toml) \
	oymb/analysis/confirm2.py oymb/analysis/why_rule.py oymb/analysis/why.py oymb/analysis/confirm_report.py \
	oymb/analysis/zoo_report.py oymb/analysis/power.py oymb/experiments/study.py $(ANALYSIS_SOURCES) \
	$(CONFIRM_2_READS),$(CONFIRM_2_WRITES),-p root data -p study studies/confirm-2.toml -p out data/confirm-2))

# exploratory: a rule for lambda (studies/why-rule.toml; docs/design.md, "A rule for lambda")
why-rule: | $(STAMP)
	$(PY) -m oymb study studies/why-rule.toml --out data/why-rule $(STUDY_ARGS)
	$(MAKE) data/notebooks/why_rule.ipynb

WHY_RULE_WRITES := figures/why_rule_ratios.png \
	$(foreach t,verdicts rule cost leads,tables/why_rule_$(t).csv tables/why_rule_$(t).md)
$(eval $(call job,data,why_rule,notebooks/why_rule.ipynb,studies/why-rule.toml \
	$(call code_file,why-rule,--study studies/why-rule.toml) oymb/analysis/why_rule.py oymb/analysis/why.py \
	oymb/analysis/confirm_report.py oymb/analysis/power.py oymb/experiments/study.py $(ANALYSIS_SOURCES) \
	$(sort $(wildcard data/why-rule/*/*.csv.gz data/why-rule/*/*.json)),$(WHY_RULE_WRITES),\
	-p root data -p study studies/why-rule.toml -p out data/why-rule))

WHY_WRITES := figures/why_gain.png \
	$(foreach t,verdicts crossing settings mountaincar gains ordering ordering_by_runner cost leads,tables/why_$(t).csv tables/why_$(t).md)
WHY_READS := $(foreach s,confirm fidelity study study-sb3 why,$(sort $(wildcard data/$(s)/*/*.csv.gz data/$(s)/*/*.json))) \
	$(foreach t,$(TASKS),data/results/$(t).csv.gz data/results/$(t).json data/results/$(t).diagnostics.csv.gz)
$(eval $(call job,data,why,notebooks/why.ipynb,studies/why.toml studies/confirm.toml studies/fidelity.toml \
	studies/beyond.toml studies/sb3.toml $(call code_file,why,--study studies/why.toml) \
	oymb/analysis/why.py oymb/analysis/confirm_report.py oymb/analysis/power.py oymb/experiments/study.py \
	$(ANALYSIS_SOURCES) $(WHY_READS),$(WHY_WRITES),\
	-p root data -p study studies/why.toml -p out data/why))

# exploratory: rl-baselines3-zoo reproduced before comparing (studies/zoo.toml; REPORT.md, "rl-baselines3-zoo")
zoo: | $(STAMP)
	$(PY) -m oymb study studies/zoo.toml --out data/zoo $(STUDY_ARGS)
	$(MAKE) data/notebooks/zoo.ipynb

# zoo_study(STUDY, TABLES): `make STUDY` runs studies/STUDY.toml into data/STUDY (finished jobs
# skipped), then its notebook: notebooks/zoo.ipynb with prefix STUDY (dashes as underscores),
# which writes the TABLES (HER alone: no comparison) and the evaluations figure
define zoo_study
$(1): | $(STAMP)
	$$(PY) -m oymb study studies/$(1).toml --out data/$(1) $$(STUDY_ARGS)
	$$(MAKE) data/notebooks/$(subst -,_,$(1)).ipynb

$(call job,data,$(subst -,_,$(1)),notebooks/zoo.ipynb,studies/$(1).toml \
	$(call code_file,$(1),--study studies/$(1).toml) oymb/analysis/zoo_report.py \
	oymb/analysis/study_report.py oymb/experiments/study.py $(ANALYSIS_SOURCES) \
	$(sort $(wildcard data/$(1)/*/*.csv.gz data/$(1)/*/*.json)),\
	figures/$(subst -,_,$(1))_evaluations.png $(foreach t,$(2),tables/$(subst -,_,$(1))_$(t).csv tables/$(subst -,_,$(1))_$(t).md),\
	-p root data -p study studies/$(1).toml -p out data/$(1) -p prefix $(subst -,_,$(1)))
endef

ZOO_WRITES := figures/zoo_evaluations.png $(foreach t,runs summary comparison time,tables/zoo_$(t).csv tables/zoo_$(t).md)
$(eval $(call job,data,zoo,notebooks/zoo.ipynb,studies/zoo.toml $(call code_file,zoo,--study studies/zoo.toml) \
	oymb/analysis/zoo_report.py \
	oymb/analysis/study_report.py oymb/experiments/study.py $(ANALYSIS_SOURCES) \
	$(sort $(wildcard data/zoo/*/*.csv.gz data/zoo/*/*.json)),$(ZOO_WRITES),\
	-p root data -p study studies/zoo.toml -p out data/zoo))

# exploratory: OYMB against HER at the zoo's TQC FetchReach entry, 10 fresh seeds
$(eval $(call zoo_study,zoo-compare,runs summary comparison time))
# exploratory: OYMB against HER on PointMaze_UMaze, 10 seeds
$(eval $(call zoo_study,zoo-umaze,runs summary comparison time))
# exploratory pilots, HER alone: which maze is the zoo's second task (cost and a floor); two more
# candidates; the mazes without the end at the goal
$(eval $(call zoo_study,zoo-maze-pilot,runs summary time))
$(eval $(call zoo_study,zoo-task-pilot,runs summary time))
$(eval $(call zoo_study,zoo-continuing-pilot,runs summary time))

# the study's notebook is a job like the others: it reruns only when a cell, the study file or
# the analysis code changed (a fresh clone renders nothing)
STUDY_WRITES := $(foreach f,forest lambda epsilon_horizon future lunarlander_definitions,figures/study_$(f).png) \
	$(foreach t,verdicts epsilon_horizon lambda future time,tables/study_$(t).csv tables/study_$(t).md)
$(eval $(call job,data,study,notebooks/study.ipynb,studies/beyond.toml $(call code_file,study,--study studies/beyond.toml) \
	oymb/analysis/study_report.py \
	oymb/experiments/study.py \
	$(ANALYSIS_SOURCES) $(sort $(wildcard data/study/*/*.csv.gz data/study/*/*.json)),$(STUDY_WRITES),\
	-p root data -p study studies/beyond.toml -p out data/study))

.PHONY: data/all build/smoke/all

clean-smoke:
	rm -rf build/smoke
