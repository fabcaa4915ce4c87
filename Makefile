# Quickstart: `make demo` and `make test`. Both create the virtual environment first when needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= runs

.PHONY: setup demo test test-fast bench weights clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[perception,dev]"
	touch $(STAMP)

demo: setup
	$(BIN)/twin brake --out $(OUT)/demo_brake

test: setup
	$(BIN)/python -m pytest -q

test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup
	$(BIN)/twin bench physics --out $(OUT)/bench_physics.json

# Reproduce the shipped perception weights (≈ 1.5 h on 2 CPU cores): detector stage 1 from scratch on
# dataset seed 1, stages 2 and 3 continued on dataset seeds 2 and 3, then the 3D-box network on seed 1.
weights: setup
	$(BIN)/twin train-detector --out $(OUT)/weights/yolov5n_stage1.pt --dataset-seed 1 --epochs 12
	$(BIN)/twin train-detector --out $(OUT)/weights/yolov5n_stage2.pt --dataset-seed 2 --epochs 10 \
		--init $(OUT)/weights/yolov5n_stage1.pt
	$(BIN)/twin train-detector --out assets/weights/yolov5n_person.pt --dataset-seed 3 --epochs 8 \
		--init $(OUT)/weights/yolov5n_stage2.pt
	$(BIN)/twin train-box3d --out assets/weights/box3d_person.pt --dataset-seed 1

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
