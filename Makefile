# Quickstart: `make demo` and `make test`. Both create the virtual environment first when needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= runs

.PHONY: setup demo test test-fast bench weights weights-update weights-yolo clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[perception,suite,logs,dev]"
	touch $(STAMP)

demo: setup
	$(BIN)/twin brake --out $(OUT)/demo_brake

test: setup
	$(BIN)/python -m pytest -q

test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup
	$(BIN)/twin bench physics --out $(OUT)/bench_physics.json

# Reproduce the previous release's YOLOv5n from scratch on today's renders (≈ 2 h on 2 CPU cores; not run end to
# end since the skinned pedestrians and street scenes landed): detector stage 1 from scratch on dataset
# seed 1, stages 2 and 3 continued on seeds 2 and 3, stage 4 on seed 4 (2000 images); the 3D-box network
# on seed 4.
weights: setup
	$(BIN)/twin train-detector --out $(OUT)/weights/yolov5n_stage1.pt --dataset-seed 1 --epochs 12
	$(BIN)/twin train-detector --out $(OUT)/weights/yolov5n_stage2.pt --dataset-seed 2 --epochs 10 \
		--init $(OUT)/weights/yolov5n_stage1.pt
	$(BIN)/twin train-detector --out $(OUT)/weights/yolov5n_stage3.pt --dataset-seed 3 --epochs 8 \
		--init $(OUT)/weights/yolov5n_stage2.pt
	$(MAKE) weights-yolo WEIGHTS_INIT=$(OUT)/weights/yolov5n_stage3.pt

# What made the shipped weights of this release: the SSDLite person detector (the vendored COCO SSDLite
# fine-tuned on twin renders, the real pedestrian video and package photographs, and hard negatives), the
# 3D-box network on the same renders. See assets/weights/README.md for the figures.
weights-update: setup
	$(BIN)/twin dataset --n 1200 --seed 5 --out $(OUT)/weights/ds5
	$(BIN)/twin label-real --out $(OUT)/weights/real
	$(BIN)/twin mine-negatives --data $(OUT)/weights/ds5 --out $(OUT)/weights/neg
	$(BIN)/twin train-ssd --twin-data $(OUT)/weights/ds5 --real $(OUT)/weights/real --negatives $(OUT)/weights/neg \
		--out assets/weights/ssdlite_person.onnx
	$(BIN)/twin train-box3d --out assets/weights/box3d_person.pt --data $(OUT)/weights/ds5

# The previous release's twin-only YOLOv5n (still shipped as assets/weights/yolov5n_person.pt, for
# --detector): stage 4 continued from the box-and-capsule stages on dataset seed 4.
WEIGHTS_INIT ?= assets/weights/yolov5n_person.pt
weights-yolo: setup
	$(BIN)/twin dataset --n 2000 --seed 4 --out $(OUT)/weights/ds4
	$(BIN)/twin train-detector --out assets/weights/yolov5n_person.pt --data $(OUT)/weights/ds4 --epochs 10 \
		--init $(WEIGHTS_INIT)

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
