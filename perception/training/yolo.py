"""Train the YOLOv5 person detector with ultralytics, offline, from a twin dataset (``twin train-detector``).

The network is built from ultralytics' ``yolov5n.yaml`` / ``yolov5s.yaml`` (anchor-free "YOLOv5u" head,
random initial weights — nothing is downloaded). The dataset is a folder in the YOLO layout written by
``twin dataset`` (``data.yaml``, ``images/{train,val}``, ``labels/{train,val}``).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import yaml

from perception.offline import configure_ultralytics

MODEL_CONFIGS = ("yolov5n.yaml", "yolov5s.yaml")
"""Network definitions that may be trained (ultralytics names)."""


@dataclass(frozen=True)
class DetectorTrainConfig:
    """Training settings (ultralytics arguments of the same meaning)."""

    model: str = "yolov5n.yaml"
    epochs: int = 15
    imgsz: int = 416
    batch: int = 16
    seed: int = 0
    workers: int = 2
    close_mosaic: int = 3
    patience: int = 100
    device: str = "cpu"
    fraction: float = 1.0

    def __post_init__(self) -> None:
        if self.model not in MODEL_CONFIGS:
            raise ValueError(f"model={self.model!r}: allowed {list(MODEL_CONFIGS)}")
        for name, lo, hi in (("epochs", 1, 1000), ("imgsz", 64, 1920), ("batch", 1, 512), ("workers", 0, 64),
                             ("close_mosaic", 0, 1000), ("seed", 0, 2**32 - 1)):
            v = getattr(self, name)
            if not (isinstance(v, int) and lo <= v <= hi):
                raise ValueError(f"{name}={v!r}: allowed integer range [{lo}, {hi}]")
        if self.imgsz % 32:
            raise ValueError(f"imgsz={self.imgsz}: must be a multiple of 32 (the network's largest stride)")
        if not (0.0 < self.fraction <= 1.0):
            raise ValueError(f"fraction={self.fraction!r}: allowed range (0, 1]")


def _dataset_yaml(data_dir: Path, tmp: Path) -> Path:
    """An absolute-path copy of ``data_dir/data.yaml`` (ultralytics resolves relative paths elsewhere)."""
    src = data_dir / "data.yaml"
    if not src.is_file():
        raise FileNotFoundError(f"{src}: no data.yaml — not a finished twin dataset (run `twin dataset`)")
    data = yaml.safe_load(src.read_text())
    names = data.get("names")
    if names not in ({0: "person"}, ["person"]):
        raise ValueError(f"{src}: names={names!r}; the person detector trains on names {{0: person}} only")
    for split in ("train", "val"):
        folder = data_dir / data[split]
        if not folder.is_dir() or not any(folder.iterdir()):
            raise ValueError(f"{src}: split {split!r} folder {folder} is missing or empty")
    data["path"] = str(data_dir.resolve())
    out = tmp / "data.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


def train_detector(data_dir: Path, out_weights: Path, cfg: DetectorTrainConfig = DetectorTrainConfig(),
                   verbose: bool = False, init_weights: Path | None = None) -> dict:
    """Train and write ``out_weights`` (a stripped ultralytics ``.pt``) plus ``<stem>.train.json``.

    ``init_weights``: start from this ultralytics ``.pt`` (a previous stage of our own training) instead of
    random weights built from ``cfg.model``; its SHA-256 is recorded.

    Returns the summary written to the JSON: settings, dataset manifest, final validation metrics
    (precision, recall, mAP50, mAP50-95 on the dataset's val split) and the weights' size.
    Nothing is written at ``out_weights`` unless training finishes.
    """
    configure_ultralytics()
    from ultralytics import YOLO

    data_dir, out_weights = Path(data_dir), Path(out_weights)
    if out_weights.suffix != ".pt":
        raise ValueError(f"out_weights={out_weights}: must end in .pt")
    with tempfile.TemporaryDirectory(prefix="train_detector_") as tmpname:
        tmp = Path(tmpname)
        data_yaml = _dataset_yaml(data_dir, tmp)
        torch_threads = os.cpu_count() or 1
        import torch
        torch.set_num_threads(torch_threads)
        init_sha = None
        if init_weights is not None:
            from perception.detection.detector import load_detector
            load_detector(Path(init_weights))  # a clear WeightsError for a bad file
            init_sha = hashlib.sha256(Path(init_weights).read_bytes()).hexdigest()
        model = YOLO(str(init_weights) if init_weights is not None else cfg.model)
        model.train(data=str(data_yaml), epochs=cfg.epochs, imgsz=cfg.imgsz, batch=cfg.batch, seed=cfg.seed,
                    deterministic=True, workers=cfg.workers, close_mosaic=cfg.close_mosaic, patience=cfg.patience,
                    device=cfg.device, fraction=cfg.fraction, pretrained=init_weights is not None, amp=False, plots=False,
                    project=str(tmp / "runs"), name="train", exist_ok=True, verbose=verbose, cache=False)
        run_dir = tmp / "runs" / "train"
        best = run_dir / "weights" / "best.pt"
        if not best.is_file():
            best = run_dir / "weights" / "last.pt"
        metrics = YOLO(str(best)).val(data=str(data_yaml), imgsz=cfg.imgsz, batch=cfg.batch, device=cfg.device,
                                      plots=False, verbose=False, project=str(tmp / "runs"), name="val",
                                      exist_ok=True, rect=True)
        box = metrics.box
        manifest_path = data_dir / "manifest.json"
        summary = {
            "settings": asdict(cfg),
            "init_weights": None if init_weights is None else {"path": str(init_weights), "sha256": init_sha},
            "dataset": {"dir": str(data_dir), **(json.loads(manifest_path.read_text()) if manifest_path.is_file() else {})},
            "val_metrics": {"precision": float(box.mp), "recall": float(box.mr), "map50": float(box.map50),
                            "map50_95": float(box.map)},
            "weights_bytes": best.stat().st_size,
        }
        out_weights.parent.mkdir(parents=True, exist_ok=True)
        part = out_weights.with_suffix(".pt.part")
        shutil.copyfile(best, part)
        os.replace(part, out_weights)
    report = out_weights.with_suffix(".train.json")
    report.write_text(json.dumps(summary, indent=2) + "\n")
    return summary
