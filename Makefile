# The two commands: `make test` and `make train` both work as the first command on a fresh clone.
# `make install` creates .venv and installs the package editable; the stamp file re-runs it only when
# pyproject.toml changes.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
ARGS   ?=

# A machine without a CUDA GPU gets the CPU wheel of torch first, so that the plain `torch`
# requirement is already satisfied and pip never pulls the multi-GB CUDA build.
HAS_CUDA := $(shell nvidia-smi -L >/dev/null 2>&1 && echo yes || echo no)
TORCH_CPU := torch==2.13.0

.PHONY: install lint test test-compile train bench bench-profile time-to-accuracy ablation-table resolution-sweep odometry-table clean-venv help

help:
	@echo "make test     install (once), check lint and format (ruff), and run the test suite"
	@echo "make lint     ruff check and ruff format --check only"
	@echo "make test-compile        the torch.compile (inductor) tests, minutes of compilation (not in make test)"
	@echo "make train    install (once) and run the main job (experiment=quick) on the embedded synthetic world"
	@echo "              ARGS=\"...\" passes Hydra overrides, e.g. ARGS=\"experiment=paper_sp data=kitti_eigen data.root=/data/kitti\""
	@echo "make bench    throughput, memory and % of the matmul / conv peak per up-sampler / resolution / precision (results/bench.md)"
	@echo "make bench-profile       torch.profiler summary of one setting's training step -> runs/bench/profile.{md,json}"
	@echo "make time-to-accuracy    train experiment=quick, wall time to val/abs_rel <= 0.25 (ARGS=\"--threshold 0.2 k=v ...\")"
	@echo "make ablation-table      the paper's Table 1 (4 variants + Godard full-res) -> results/ablation.{md,tex,json}"
	@echo "                         SEEDS=\"0 1\" (every table): every run once per seed, cells mean +- std"
	@echo "make resolution-sweep    the paper's Fig. 3 (metrics vs resolution) -> results/resolution_sweep.{md,tex,json,png}"
	@echo "make odometry-table      the paper's Table 2 (pose stage and constant-velocity baseline) -> results/odometry.{md,tex,json}"
	@echo "                         DATA= RES= TRAINER= choose the setting (default: synthetic world, CPU sizes, cpu);"
	@echo "                         e.g. DATA=kitti_eigen RES=1024x384 TRAINER=ddp_8xv100 for the paper's;"
	@echo "                         odometry-table: DATA= is the evaluation data (synthetic_odometry, kitti_odometry: the"
	@echo "                         paper's, kitti_odometry_sfmlearner), STEREO_DATA= POSE_DATA= override its stages' data"
	@echo "                         (conf/tables/odometry.yaml); ARGS=\"k=v ...\" for every run"
	@echo "make install  create $(VENV) and install superdepth editable with its dev extra"

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
ifeq ($(HAS_CUDA),no)
	$(PY) -m pip install --quiet $(TORCH_CPU)
endif
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

install: $(STAMP)

# Lint and format check first (ruff, configured in pyproject.toml): a few seconds, then the suite.
lint: $(STAMP)
	$(VENV)/bin/ruff check src tests experiments hubconf.py
	$(VENV)/bin/ruff format --check src tests experiments hubconf.py

# One pytest worker per core (pytest-xdist), each test module kept on one worker so that its module-scoped
# fixtures are built once; tests/conftest.py gives each worker its share of the cores as torch threads.
# TEST_WORKERS=1 runs the suite in this process, as plain pytest does.
TEST_WORKERS ?= $(shell nproc 2>/dev/null || echo 1)

test: lint
	$(PY) -m pytest $(if $(filter-out 1,$(TEST_WORKERS)),-n $(TEST_WORKERS) --dist loadscope) $(ARGS)

# The torch.compile (inductor) tests: minutes of kernel compilation, so not part of `make test`.
test-compile: $(STAMP)
	$(PY) -m pytest -m inductor $(ARGS)

train: $(STAMP)
	$(PY) -m superdepth.train experiment=quick $(ARGS)

# The tables of results/ are replaced only by a run of the default setting or with PUBLISH=--publish: any ARGS or any
# of DATA / RES / RESOLUTIONS / TRAINER / STEREO_DATA / POSE_DATA (another setting, or a smoke run such as
# ARGS="trainer.max_steps=5 ...") writes its tables beside the runs, in runs/tables/ (make bench: runs/bench/).
# SEEDS (with RESTORE=1: seeds added to the published records) and RESTORE keep the setting, so they publish.
SETTING      = $(strip $(ARGS)$(DATA)$(RES)$(RESOLUTIONS)$(TRAINER)$(STEREO_DATA)$(POSE_DATA))
PUBLISH     ?= $(if $(SETTING),,--publish)

# Training / inference throughput per up-sampler, resolution, precision, memory format -> results/bench.{json,md}
bench: $(STAMP)
	$(PY) -m superdepth.bench $(PUBLISH) $(ARGS)

# Where one setting's training step spends its time (ARGS="--resolution 1024x384 --upsampler resize_conv ...").
bench-profile: $(STAMP)
	$(PY) -m superdepth.bench profile $(ARGS)

# Wall time of `make train`'s experiment to a validation Abs Rel, from its TensorBoard events -> <run>/time_to_accuracy.*
time-to-accuracy: $(STAMP)
	$(PY) -m superdepth.bench time-to-accuracy $(ARGS)

# The table drivers (experiments/). Runs live in runs/tables/ and are reused (or resumed) when they exist.
DATA        ?=
RES         ?=
RESOLUTIONS ?=
TRAINER     ?=
STEREO_DATA ?=
POSE_DATA   ?=
# RESTORE=1: first restore the published table's run records (results/<table>_runs/) where runs/tables/ lacks
# the runs, so that e.g. SEEDS="0 1" trains only seed 1 on a machine that never held seed 0's runs.
RESTORE     ?=
# ARGS go first on the drivers' command lines: --seeds (one or more integers) and --restore-runs (an optional
# folder) would take overrides that follow them as their own values.
TABLE_FLAGS  = $(if $(DATA),--data $(DATA)) $(if $(TRAINER),--trainer $(TRAINER)) $(PUBLISH) $(if $(RESTORE),--restore-runs)

ablation-table: $(STAMP)
	$(PY) experiments/ablation_table.py $(ARGS) $(TABLE_FLAGS) $(if $(RES),--resolution $(RES)) $(if $(SEEDS),--seeds $(SEEDS))

resolution-sweep: $(STAMP)
	$(PY) experiments/resolution_sweep.py $(ARGS) $(TABLE_FLAGS) $(if $(RESOLUTIONS),--resolutions "$(RESOLUTIONS)") $(if $(SEEDS),--seeds $(SEEDS))

odometry-table: $(STAMP)
	$(PY) experiments/odometry_table.py $(ARGS) $(TABLE_FLAGS) $(if $(STEREO_DATA),--stereo-data $(STEREO_DATA)) \
		$(if $(POSE_DATA),--pose-data $(POSE_DATA)) $(if $(RES),--resolution $(RES)) $(if $(SEEDS),--seeds $(SEEDS))

clean-venv:
	rm -rf $(VENV)
