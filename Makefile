# vtgrasp — the stage graph and the two set-up-free entry points (`make demo`, `make test`).
# Every target bootstraps the virtual environment it needs; `make help` lists them.
SHELL := /bin/bash
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
VTG    := $(VENV)/bin/vtgrasp
STAMP  := $(VENV)/.vtgrasp-installed
OUT    ?= runs

.PHONY: help
help: ## list the targets
	@grep -E '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | \
	  awk 'BEGIN {FS = ":.*?## "}; {printf "  \033[36m%-14s\033[0m %s\n", $$1, $$2}'

.PHONY: sysdeps
sysdeps: ## system library open3d needs (libusb-1.0-0); installs it when run as root
	@if ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then :; \
	elif [ "$$(id -u)" = "0" ]; then \
	  echo "installing libusb-1.0-0 (needed by open3d)"; \
	  (apt-get update -qq && apt-get install -y -qq libusb-1.0-0 >/dev/null) || \
	  { echo "error: could not install libusb-1.0-0 with apt-get; install it and rerun"; exit 1; }; \
	else \
	  echo "error: open3d needs the system library libusb-1.0-0; run 'sudo apt-get install -y libusb-1.0-0' and rerun"; \
	  exit 1; \
	fi

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory sysdeps
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first: 2.13.0 (CPU) comes from local disk; anything else pulls a CUDA build
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	@touch $@

.PHONY: venv
venv: $(STAMP) ## create .venv and install vtgrasp with its dependencies

.PHONY: test
test: $(STAMP) ## run the test suite (without `slow` tests)
	$(PY) -m pytest -q -m "not slow and not bench"

.PHONY: test-all
test-all: $(STAMP) ## run every test, slow ones included (not the benchmarks)
	$(PY) -m pytest -q -m "not bench"

BENCH_BASELINE ?= 97b4e84
BENCH_GRASPS   ?= 200

.PHONY: bench
bench: $(STAMP) ## speed: issue 15's figures, previous (BENCH_BASELINE) and current, -> $(OUT)/bench.json
	@mkdir -p $(OUT)
	$(PY) -m pytest -q -m bench tests/benchmarks --benchmark-json=$(OUT)/bench_pieces.json
	$(PY) tests/benchmarks/figures.py $(OUT)/bench.json --baseline $(BENCH_BASELINE) \
	  --scenes $(OUT)/bench/scenes --collect $(BENCH_GRASPS)
	@echo "wrote $(OUT)/bench.json (figures, previous vs current) and $(OUT)/bench_pieces.json"

.PHONY: lint
lint: $(STAMP) ## ruff check + format check + mypy (strict on stages/sim, stages/episode)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

.PHONY: urdf
urdf: $(STAMP) ## regenerate data/robots/*.urdf from stages/robot/description.py
	$(PY) -m stages.robot.urdf_writer data/robots

.PHONY: docs
docs: $(STAMP) ## regenerate docs/config-reference.md from the config dataclasses
	$(PY) -m vtgrasp_cli.config_reference docs/config-reference.md

.PHONY: demo
demo: $(STAMP) ## the whole pipeline on one object with the shipped checkpoints -> $(OUT)/demo
	$(VTG) demo --object mustard --yaw 30 --out $(OUT)/demo

# ---------------------------------------------------------------- data, checkpoints, experiments
GRASPS  ?= 13831
DATA    ?= $(OUT)/dataset/grasps.h5
# m: each heuristic preshape also tried backed off along its approach (collect --back-offs)
BACK_OFFS ?= 0,0.015,0.03,0.045
CKPT    ?= data/checkpoints
WORKERS ?= 2
# epochs for the paper-scale DATA on one CPU core each (a budget,
# docs/experiments/2026-12-24-dataset-and-checkpoints.md): 8 autoencoder epochs see 9x the grids the 12 epochs on 1,005 rows saw, 30 PointSDF
# epochs 7x the views of 60; Lu et al. trained 90 epochs on a GPU
AE_EPOCHS  ?= 8
CLF_EPOCHS ?= 90
SDF_EPOCHS ?= 30
YCB        ?= ../shared/ycb

.PHONY: dataset
dataset: $(STAMP) ## collect (or resume) GRASPS grasps on the train set -> $(DATA)
	$(VTG) collect --objects train --grasps $(GRASPS) --seed 0 --workers $(WORKERS) \
	  --back-offs $(BACK_OFFS) --out $(DATA) $$(test -f $(DATA) && echo --resume)

.PHONY: checkpoints checkpoints-classifiers checkpoints-sdf
# RESTART=1: train from scratch where $(CKPT) holds checkpoints of other data or settings (the
# trainers refuse to resume those)
TRAIN_RESTART := $(if $(RESTART),--restart)

checkpoints: $(STAMP) ## train autoencoder, classifiers and PointSDF on $(DATA) -> $(CKPT) (resumes; RESTART=1 from scratch)
	$(MAKE) --no-print-directory -j$(WORKERS) checkpoints-classifiers checkpoints-sdf

checkpoints-classifiers: $(STAMP) ## the autoencoder, then h_p, h_c and the MDNs -> $(CKPT)
	$(VTG) train-autoencoder --data $(DATA) --out $(CKPT)/autoencoder.pt --epochs $(AE_EPOCHS) \
	  $(TRAIN_RESTART)
	$(VTG) train-classifiers --data $(DATA) --autoencoder $(CKPT)/autoencoder.pt \
	  --out $(CKPT)/classifiers.pt --epochs $(CLF_EPOCHS) $(TRAIN_RESTART)

checkpoints-sdf: $(STAMP) ## PointSDF and its real-YCB evaluation -> $(CKPT)
	$(VTG) train-sdf --data $(DATA) --out $(CKPT)/pointsdf.pt --epochs $(SDF_EPOCHS) \
	  $(if $(wildcard $(YCB)),--eval-objects $(YCB)) $(TRAIN_RESTART)
	$(if $(wildcard $(YCB)),$(VTG) eval-sdf --model $(CKPT)/pointsdf.pt --objects $(YCB) \
	  --out $(CKPT)/pointsdf.ycb.json)

CURVES      ?= $(OUT)/curves
CURVE_SIZES ?= 1000 3000 7000 14000
.PHONY: curves
# the autoencoder is $(CKPT)'s (trained on the training objects' grids of the whole file, no
# labels): the curve varies the labelled grasps the classifiers learn from
curves: $(STAMP) ## learning curve: h_p, h_c on the first N grasps of $(DATA), same unseen objects -> $(CURVES)/curves.json
	for n in $(CURVE_SIZES); do \
	  $(VTG) train-classifiers --data $(DATA) --autoencoder $(CKPT)/autoencoder.pt \
	    --out $(CURVES)/n$$n/classifiers.pt --epochs $(CLF_EPOCHS) --train-grasps $$n || exit 1; \
	done
	$(PY) -m stages.evaluation.learning_curve $(CURVES)

SMOKE := $(OUT)/smoke
.PHONY: smoke
smoke: $(STAMP) ## tiny end-to-end run: collect 12 -> train 1 epoch -> plan -> execute -> evaluate (CI)
	rm -rf $(SMOKE)
	$(VTG) collect --objects train --grasps 12 --seed 0 --workers $(WORKERS) \
	  --back-offs $(BACK_OFFS) --out $(SMOKE)/grasps.h5
	$(VTG) train-autoencoder --data $(SMOKE)/grasps.h5 --out $(SMOKE)/models/autoencoder.pt \
	  --epochs 1 --val-fraction 0.3
	$(VTG) train-classifiers --data $(SMOKE)/grasps.h5 --autoencoder $(SMOKE)/models/autoencoder.pt \
	  --out $(SMOKE)/models/classifiers.pt --epochs 1 --val-fraction 0.3
	$(VTG) train-sdf --data $(SMOKE)/grasps.h5 --out $(SMOKE)/models/pointsdf.pt --epochs 1 \
	  --val-fraction 0.3
	$(VTG) evaluate --experiment grasping --object mustard --poses 1 --methods ours,b1,b4 \
	  --models $(SMOKE)/models --workers 1 --config data/configs/evaluate/no-pictures.toml \
	  --out $(SMOKE)/eval
	$(PY) -m stages.evaluation.smoke_check $(SMOKE)/eval ours b1 b4

.PHONY: reproduce
reproduce: $(STAMP) ## paper scale: collect 13,831 grasps, train, both experiments (resumable)
	$(MAKE) --no-print-directory dataset GRASPS=13831 DATA=$(OUT)/reproduce/grasps.h5
	$(MAKE) --no-print-directory checkpoints DATA=$(OUT)/reproduce/grasps.h5 CKPT=$(OUT)/reproduce/models
	$(VTG) evaluate --experiment grasping --models $(OUT)/reproduce/models --workers $(WORKERS) \
	  --out $(OUT)/reproduce/grasping
	$(VTG) evaluate --experiment contact --models $(OUT)/reproduce/models --workers $(WORKERS) \
	  --out $(OUT)/reproduce/contact

COMPARE ?= $(OUT)/model-comparisons
PRESETS := data/configs/evaluate
.PHONY: model-comparisons
# what the learned models buy, on nine yaws per object (162 scenes per method): ours against
# B3 and the heuristic preshape, ours without h_p's term, the h_c gate with regrasps against no
# gate, and ours on the real YCB scans; each pair compared scene by scene (McNemar)
model-comparisons: $(STAMP) ## ours vs B3 / heuristic / no h_p term / h_c gate, 162 scenes each -> $(COMPARE)
	$(VTG) evaluate --experiment grasping --methods ours,b3,heuristic --poses 9 --models $(CKPT) \
	  --workers $(WORKERS) --config $(PRESETS)/no-pictures.toml --out $(COMPARE)/grasping
	$(VTG) evaluate --experiment grasping --methods ours --poses 9 --models $(CKPT) \
	  --workers $(WORKERS) --config $(PRESETS)/no-pictures.toml --config $(PRESETS)/no-hp.toml \
	  --out $(COMPARE)/no_hp
	$(VTG) evaluate --experiment grasping --methods ours --poses 9 --models $(CKPT) \
	  --workers $(WORKERS) --config $(PRESETS)/no-pictures.toml --config $(PRESETS)/hc-gate.toml \
	  --out $(COMPARE)/hc_gate
	$(if $(wildcard $(YCB)),$(VTG) evaluate --experiment grasping --objects $(YCB) --methods ours \
	  --poses 9 --models $(CKPT) --workers $(WORKERS) --config $(PRESETS)/no-pictures.toml \
	  --out $(COMPARE)/ycb)
	$(VTG) compare $(COMPARE)/grasping $(COMPARE)/no_hp --methods ours --out $(COMPARE)/no_hp.json
	$(VTG) compare $(COMPARE)/grasping $(COMPARE)/hc_gate --methods ours --out $(COMPARE)/hc_gate.json

.PHONY: docs-pictures
docs-pictures: $(STAMP) ## regenerate the pictures committed under docs/
	$(VTG) robot show --out docs/robot.png && rm -f docs/robot.png.manifest.json
	$(PY) -m stages.grasp_gallery docs/grasps.png 6

.PHONY: clean
clean: ## remove caches (keeps .venv)
	rm -rf .pytest_cache .ruff_cache .mypy_cache build dist
