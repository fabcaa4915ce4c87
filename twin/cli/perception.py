"""``twin`` perception commands: train-detector, train-box3d, eval-perception, eval-realism, eval-real-photos."""
from __future__ import annotations

import math
import tempfile
from pathlib import Path

import click

from twin.cli.options import (Bounded, Box3dFile, ClassSpec, DatasetDir, DetectorSpec, InputPath, LIGHTINGS,
                              OutputFile, camera_models, check_file, config_errors, imgsz_option, out_dir_option,
                              refuse, seed_option)

DETECTOR_RECIPE = {"dataset_n": 1500, "dataset_seed": 1, "epochs": 12, "imgsz": 416, "batch": 16, "seed": 0}
"""How the shipped detector was trained (the defaults of ``twin train-detector``)."""
BOX3D_RECIPE = {"epochs": 40, "w_dim": 4.0, "seed": 0}
"""How the shipped 3D-box network was trained (the defaults of ``twin train-box3d``, same dataset)."""
REALISM_SOURCES = ("paper_static", "crossing", "occluded_child", "dataset")
"""Pedestrian sources of ``twin eval-realism`` (``twin.scenarios.realism_eval.SOURCES``)."""


def _weights_out_option(f):
    return click.option("--out", type=OutputFile((".pt",)), required=True,
                        help="Weights file to write (.pt); a <stem>.train.json report goes beside it.")(f)


def _training_data_options(labels3d: bool):
    """``--data``, ``--dataset-n`` and ``--dataset-seed``, shared by the training commands."""
    def wrap(f):
        for decorator in reversed((
            click.option("--data", type=DatasetDir(labels3d=labels3d), default=None,
                         help="A `twin dataset` folder (2D labels and labels3d, at least one image in each split). "
                              "Default: generate one with --dataset-n/--dataset-seed."),
            click.option("--dataset-n", type=Bounded(10, 1_000_000, integer=True),
                         default=DETECTOR_RECIPE["dataset_n"], show_default=True,
                         help="Images to generate when --data is not given."),
            seed_option("Seed of the generated dataset.", default=DETECTOR_RECIPE["dataset_seed"],
                        name="--dataset-seed"),
        )):
            f = decorator(f)
        return f
    return wrap


def _check_report(out: Path) -> None:
    check_file(out.with_suffix(".train.json"), "--out", (".json",))


def _dataset(data: Path | None, n: int, seed: int, tmp: Path) -> Path:
    if data is not None:
        return data
    from twin.scenarios.dataset import DatasetConfig, generate_dataset
    out = tmp / "dataset"
    generate_dataset(DatasetConfig(n=n, seed=seed), out, progress=True)
    return out


@click.command("train-detector")
@_weights_out_option
@_training_data_options(labels3d=False)
@click.option("--model", type=click.Choice(["yolov5n.yaml", "yolov5s.yaml"]), default="yolov5n.yaml",
              show_default=True, help="Network definition (built from scratch; nothing is downloaded).")
@click.option("--epochs", type=Bounded(1, 1000, integer=True), default=DETECTOR_RECIPE["epochs"], show_default=True)
@imgsz_option("Training input size, px (multiple of 32).", default=DETECTOR_RECIPE["imgsz"])
@click.option("--batch", type=Bounded(1, 512, integer=True), default=DETECTOR_RECIPE["batch"], show_default=True)
@seed_option("Training seed.", default=DETECTOR_RECIPE["seed"])
@click.option("--fraction", type=Bounded(0, 1, lo_open=True), default=1.0, show_default=True,
              help="Share of the training images used.")
@click.option("--init", "init_weights", type=InputPath(suffixes=(".pt",)), default=None,
              help="Start from these ultralytics weights (a previous training stage) instead of random ones.")
def train_detector(out, data, dataset_n, dataset_seed, model, epochs, imgsz, batch, seed, fraction,
                   init_weights) -> None:
    """Train the YOLOv5 person detector on twin renders (defaults: the shipped weights' recipe)."""
    _check_report(out)
    from perception.errors import WeightsError
    from perception.training.yolo import DetectorTrainConfig, train_detector as train
    with config_errors({"model": "--model", "epochs": "--epochs", "imgsz": "--imgsz", "batch": "--batch",
                        "seed": "--seed", "fraction": "--fraction"}):
        cfg = DetectorTrainConfig(model=model, epochs=epochs, imgsz=imgsz, batch=batch, seed=seed, fraction=fraction)
    with tempfile.TemporaryDirectory(prefix="twin_train_") as tmp:
        try:
            summary = train(_dataset(data, dataset_n, dataset_seed, Path(tmp)), out, cfg, verbose=True,
                            init_weights=init_weights)
        except WeightsError as err:
            raise click.ClickException(str(err)) from None
    m = summary["val_metrics"]
    click.echo(f"val precision {m['precision']:.3f}, recall {m['recall']:.3f}, mAP50 {m['map50']:.3f}, "
               f"mAP50-95 {m['map50_95']:.3f}; {summary['weights_bytes'] / 1e6:.1f} MB written {out}")


@click.command("train-box3d")
@_weights_out_option
@_training_data_options(labels3d=True)
@click.option("--epochs", type=Bounded(1, 1000, integer=True), default=BOX3D_RECIPE["epochs"], show_default=True)
@click.option("--dim-weight", type=Bounded(0, 100), default=BOX3D_RECIPE["w_dim"], show_default=True,
              help="Loss weight of the dimension residual (the paper uses 0.6).")
@seed_option("Training seed.", default=BOX3D_RECIPE["seed"])
def train_box3d(out, data, dataset_n, dataset_seed, epochs, dim_weight, seed) -> None:
    """Train the 3D-box network (dimensions + MultiBin orientation) on twin crops."""
    _check_report(out)
    import json

    from perception.training.box3d import train_box3d as train
    with tempfile.TemporaryDirectory(prefix="twin_train_") as tmp:
        summary = train([_dataset(data, dataset_n, dataset_seed, Path(tmp))], out, epochs=epochs, seed=seed,
                        w_dim=dim_weight)
    click.echo(f"written {out}; val: {json.dumps(summary.get('val'))[:600]}")


@click.command("eval-perception")
@out_dir_option("Output folder: results.json, frames.csv, detection_range.png.", required=True)
@click.option("--seeds", type=Bounded(1, 100, integer=True), default=3, show_default=True,
              help="Appearance seeds per lighting (0 … N−1; never used in training).")
@click.option("--lighting", "lightings", type=click.Choice(LIGHTINGS), multiple=True,
              help="Lighting(s) to test (repeat the option). Default: day, dusk and night.")
@click.option("--seconds-per-range", type=Bounded(0.1, 60, "s"), default=5.0, show_default=True,
              help="Time the pedestrian stands at each test range, s (at least one frame: ≥ 1/--fps).")
@click.option("--fps", type=Bounded(1, 60, "Hz"), default=15.0, show_default=True, help="Camera frame rate, Hz.")
@click.option("--noise", type=Bounded(0, 50, "DN"), default=2.0, show_default=True,
              help="Std of the Gaussian sensor noise added to each frame, digital numbers (0–255 scale).")
@click.option("--detector", type=DetectorSpec(), default=None,
              help="Detector: a YOLOv5-repository or ultralytics .pt, an ONNX export of either, or coco-ssdlite "
                   "(the vendored COCO SSDLite, sliced over the road). Default: shipped.")
@click.option("--detector-class", type=ClassSpec("a class name or index"), default=None,
              help="Class the detector's boxes are pedestrians of, by name or index [default: person, or the "
                   "single class of a one-class model].")
@click.option("--backend", type=click.Choice(["auto", "ultralytics", "onnx"]), default="auto", show_default=True,
              help="Detector runtime of an ultralytics .pt: auto (ultralytics for .pt, onnxruntime for .onnx); onnx "
                   "with a .pt exports it first (cached).")
@imgsz_option("Detector input size of an ultralytics .pt, px (multiple of 32; default 416, the shipped model's).")
@click.option("--box3d", type=Box3dFile(), default=None,
              help="3D-box network: the project's format or a skhadem/3D-BoundingBox checkpoint. Default: shipped.")
@click.option("--no-tracker", is_flag=True, help="Report no tracked range (tracker off).")
def eval_perception(out, seeds, lightings, seconds_per_range, fps, noise, detector, detector_class, backend, imgsz,
                    box3d, no_tracker) -> None:
    """The paper's static test: one pedestrian at 5–25 m, detection rate and range errors per range."""
    if seconds_per_range * fps < 1.0 - 1e-9:
        refuse(f"--seconds-per-range {seconds_per_range:g} s at --fps {fps:g} Hz is fewer than one frame per "
               f"range; allowed --seconds-per-range × --fps ≥ 1 (here --seconds-per-range ≥ {1.0 / fps:.4g} s)")
    from perception.errors import WeightsError
    from twin.scenarios.perception_eval import PerceptionEvalConfig, run_perception_eval
    from twin.sensors.models import models_record
    from twin.sensors.perception import DEFAULT_IMGSZ, make_detector
    with config_errors({"seconds_per_range": "--seconds-per-range", "fps": "--fps", "seeds": "--seeds",
                        "lightings": "--lighting", "noise_dn": "--noise"}):
        cfg = PerceptionEvalConfig(seconds_per_range=seconds_per_range, fps=fps, seeds=tuple(range(seeds)),
                                   lightings=tuple(dict.fromkeys(lightings)) or LIGHTINGS, noise_dn=noise)
    opts = {"detector": detector, "detector_class": detector_class, "box3d": box3d}
    legacy = backend != "auto" or imgsz is not None
    if legacy and (detector == "coco-ssdlite" or detector_class is not None):
        refuse("--backend and --imgsz apply to an ultralytics .pt or .onnx --detector without --detector-class "
               "(other families run at their own input size)")
    if legacy and detector is None:
        refuse("--backend and --imgsz apply to a YOLO --detector (.pt or .onnx); the shipped SSDLite person "
               "detector runs on onnxruntime at its fixed 352×640 input")
    det, b3 = camera_models(opts)
    if legacy:
        info = getattr(det, "info", None)
        try:
            det = make_detector(None if detector is None else Path(detector), backend=backend,
                                imgsz=imgsz or DEFAULT_IMGSZ)
        except (WeightsError, ValueError) as err:
            refuse(f"--detector {detector or 'shipped'}: {' '.join(str(err).split())}")
        det.info = info             # the same file (sha256, class); the runtime and size are in backend, imgsz
    meta = {"detector": str(detector or "shipped"), "backend": backend, "imgsz": imgsz or DEFAULT_IMGSZ,
            "box3d": str(box3d or "shipped"), "tracker": not no_tracker, "models": models_record(det, b3)}
    res = run_perception_eval(cfg, out, detector=det, box3d=b3, tracker=not no_tracker, meta=meta, progress=True)
    for lighting, entry in res["by_lighting"].items():
        parts = []
        for key, e in entry["per_range"].items():
            raw, tr = e["raw_3d"]["rmse_pct"], e["tracked"]["rmse_pct"]
            parts.append(f"{key} m: recall {_fmt(e['detection_rate'], 2)} prec {_fmt(e['precision'], 2)} "
                         f"raw {_fmt(raw, 1)}% tracked {_fmt(tr, 1)}%")
        click.echo(f"{lighting}: " + "; ".join(parts))
    click.echo(f"daylight targets met: {res['targets_met_daylight']}; written {out}/")


def _fmt(v, digits: int) -> str:
    """A number with ``digits`` decimals; ``n/a`` for a missing (None or NaN) one."""
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


@click.command("eval-realism")
@out_dir_option("Output folder: results.json, per_pedestrian.csv, worst_misses.png.", required=True)
@click.option("--seeds", type=Bounded(1, 100, integer=True), default=3, show_default=True,
              help="Appearance seeds (0 … N−1) of paper_static, crossing and occluded_child.")
@click.option("--lighting", "lightings", type=click.Choice(LIGHTINGS), multiple=True,
              help="Lighting(s) to render (repeat the option). Default: day, dusk and night.")
@click.option("--source", "sources", type=click.Choice(REALISM_SOURCES), multiple=True,
              help="Source(s) of pedestrians (repeat the option). Default: all four.")
@click.option("--dataset-n", type=Bounded(1, 10_000, integer=True), default=60, show_default=True,
              help="Images of the `twin dataset`-style sample, per lighting.")
@seed_option("Seed of the dataset sample.", default=11, name="--dataset-seed")
@click.option("--static-fps", type=Bounded(1, 60, "Hz"), default=2.0, show_default=True,
              help="Frame rate of paper_static (10 s: 2 s at each of 5, 10, 15, 20, 25 m), Hz.")
@click.option("--moving-fps", type=Bounded(1, 60, "Hz"), default=5.0, show_default=True,
              help="Frame rate of crossing and occluded_child, Hz.")
@click.option("--detector", type=InputPath(), default=None,
              help="Detector: a TensorFlow Object Detection API .onnx (SSD), or any COCO / person "
                   "YOLOv5-ultralytics .pt or .onnx (person class used). Default: the shipped COCO "
                   "SSDLite-MobileNetV2 (real photographs only).")
@click.option("--backend", type=click.Choice(["auto", "ultralytics", "onnx"]), default="auto", show_default=True,
              help="YOLO runtime: auto (ultralytics for .pt, onnxruntime for .onnx); onnx with a .pt exports "
                   "it first (cached). SSD graphs always run on onnxruntime.")
@imgsz_option("YOLO input side, px (multiple of 32; default 416, or a fixed-shape ONNX model's own); each window "
              "is resized to it. SSDLite: fixed 300.")
def eval_realism(out, seeds, lightings, sources, dataset_n, dataset_seed, static_fps, moving_fps, detector,
                 backend, imgsz) -> None:
    """Realism check: how often a detector trained only on real photographs finds the twin's pedestrians."""
    if detector is None and (backend != "auto" or imgsz is not None):
        refuse("--backend and --imgsz apply to a YOLO --detector; the default SSDLite runs on onnxruntime at its "
               "fixed 300 px input")
    from perception.errors import WeightsError
    from twin.scenarios.realism_eval import RealismEvalConfig, load_realism_detector, run_realism_eval
    with config_errors({"seeds": "--seeds", "lightings": "--lighting", "sources": "--source",
                        "dataset_n": "--dataset-n", "dataset_seed": "--dataset-seed", "static_fps": "--static-fps",
                        "moving_fps": "--moving-fps"}):
        cfg = RealismEvalConfig(seeds=tuple(range(seeds)), lightings=tuple(dict.fromkeys(lightings)) or LIGHTINGS,
                                sources=tuple(dict.fromkeys(sources)) or REALISM_SOURCES, dataset_n=dataset_n,
                                dataset_seed=dataset_seed, static_fps=static_fps, moving_fps=moving_fps)
    try:
        det = load_realism_detector(detector, backend=backend, imgsz=imgsz)
    except (WeightsError, ValueError) as err:
        raise click.BadParameter(" ".join(str(err).split()), param_hint="'--detector'") from None
    res = run_realism_eval(cfg, out, det, progress=True)
    for source, by_light in res["sources"].items():
        parts = []
        for lighting, entry in by_light.items():
            o = entry["overall"]
            share = "—" if o["share_found"] is None else f"{o['share_found']:.2f}"
            parts.append(f"{lighting} {share} of {o['pedestrians']}")
        click.echo(f"{source}: found " + ", ".join(parts))
    checks = res["checks"]
    click.echo(f"targets: paper_static day {checks['paper_static_day']['met']}, dusk "
               f"{checks['paper_static_dusk']['met']}, dataset day {checks['dataset_day']['met']} "
               f"(None: not run); {res['timing_s']['windows']} windows in {res['timing_s']['total']:.0f} s; "
               f"written {out}/")


@click.command("eval-real-photos")
@out_dir_option("Output folder: results.json and detections.png.", required=True)
@click.option("--detector", type=InputPath(), default=None,
              help="Person detector .pt/.onnx (default: the shipped twin-trained YOLOv5n).")
@click.option("--photos", type=InputPath(folder=True, contents=("images", (".jpg", ".jpeg", ".png"))), default=None,
              help="Also a folder of your own photographs: images/*.jpg|png with YOLO labels/*.txt "
                   "(class 0 = person).")
@imgsz_option("Detector input side, px (multiple of 32).", default=416)
@click.option("--threshold", type=Bounded(0, 1, lo_open=True), default=0.3, show_default=True,
              help="Score from which a detection counts (found, or a false box); the targets are judged at 0.5.")
@click.option("--video", type=InputPath(suffixes=(".avi", ".mp4", ".mkv")), default=None,
              help="Real pedestrian video whose held-out frames 600–794 are scored against SSDLite labels "
                   "(default: the vendored assets/real/vtest.avi).")
@click.option("--no-video", is_flag=True, help="Skip the held-out video frames.")
def eval_real_photos(out, detector, photos, imgsz, threshold, video, no_video) -> None:
    """Does a detector carry over to real imagery? People found and false boxes in photographs and held-out video."""
    from perception.detection.detector import load_detector
    from perception.errors import WeightsError
    from twin.scenarios.real_photos import run_real_photo_eval
    from twin.sensors.perception import DEFAULT_DETECTOR, make_detector
    if no_video and video is not None:
        refuse("--video and --no-video: give one")
    assets = Path(__file__).resolve().parents[2] / "assets"
    video = None if no_video else (video or assets / "real" / "vtest.avi")
    path = detector or DEFAULT_DETECTOR
    try:
        if Path(path).suffix.lower() == ".onnx":
            from perception.detection.ssd_person import is_ssd_person_onnx
            if is_ssd_person_onnx(path):
                det = make_detector(path, conf=min(0.05, threshold))
            else:
                det = load_detector(path, conf=min(0.05, threshold), imgsz=imgsz)
        else:
            det = load_detector(path, conf=min(0.05, threshold), imgsz=imgsz)
    except (WeightsError, ValueError) as err:
        raise click.BadParameter(" ".join(str(err).split()), param_hint="'--detector'") from None
    try:
        res = run_real_photo_eval(det, out, photos_dir=photos, threshold=threshold, detector_path=path, video=video,
                                  ssdlite_path=assets / "weights" / "ssdlite_mobilenet_v2_coco.onnx")
    except ValueError as err:
        raise click.BadParameter(" ".join(str(err).split()), param_hint="'--photos'") from None
    parts = [f"{k}: {t['found']}/{t['persons']} found, {t['false_boxes']} false" for k, t in res["by_size"].items()]
    t = res["total"]
    click.echo(f"{t['found']} of {t['persons']} people found, {t['false_boxes']} false boxes (score ≥ "
               f"{threshold}) — " + "; ".join(parts))
    v = res.get("video")
    if v is not None:
        click.echo(f"held-out video frames: recall {v['recall']:.3f} ({v['found']} of {v['persons']}), "
                   f"{v['false_boxes_per_frame']:.2f} false boxes per frame over {v['frames']} frames")
    tg = res["targets"]
    click.echo("targets at score 0.5: " + ", ".join(
        f"{k} {tg[k]['value']:.3f} ({'met' if tg[k].get('met') else 'not met'})" for k in tg
        if isinstance(tg[k], dict) and tg[k].get("value") is not None and "met" in tg[k]) + f"; written {out}/")
