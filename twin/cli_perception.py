"""``twin`` perception commands: train-detector, train-box3d, eval-perception, eval-realism, bench perception."""
from __future__ import annotations

import tempfile
from pathlib import Path

import click

from twin.cli_types import Bounded

DETECTOR_RECIPE = {"dataset_n": 1500, "dataset_seed": 1, "epochs": 12, "imgsz": 416, "batch": 16, "seed": 0}
"""How the shipped detector was trained (the defaults of ``twin train-detector``)."""
BOX3D_RECIPE = {"epochs": 40, "w_dim": 4.0, "seed": 0}
"""How the shipped 3D-box network was trained (the defaults of ``twin train-box3d``, same dataset)."""


def _weights_error(err: Exception) -> click.ClickException:
    return click.ClickException(str(err))


def _dataset(data: Path | None, n: int, seed: int, tmp: Path) -> Path:
    if data is not None:
        return data
    from twin.scenarios.dataset import DatasetConfig, generate_dataset
    out = tmp / "dataset"
    generate_dataset(DatasetConfig(n=n, seed=seed), out, progress=True)
    return out


def _training_data_options(f):
    """``--data``, ``--dataset-n`` and ``--dataset-seed``, shared by the training commands."""
    for decorator in reversed((
        click.option("--data", type=click.Path(file_okay=False, exists=True, path_type=Path), default=None,
                     help="A `twin dataset` folder (2D labels and labels3d). Default: generate one with "
                          "--dataset-n/--dataset-seed."),
        click.option("--dataset-n", type=Bounded(10, 1_000_000, integer=True), default=DETECTOR_RECIPE["dataset_n"],
                     show_default=True, help="Images to generate when --data is not given."),
        click.option("--dataset-seed", type=Bounded(0, 2**32 - 1, integer=True),
                     default=DETECTOR_RECIPE["dataset_seed"], show_default=True,
                     help="Seed of the generated dataset."),
    )):
        f = decorator(f)
    return f


def register(main: click.Group, bench_group: click.Group) -> None:
    """Add the perception commands to the ``twin`` group and its ``bench`` subgroup."""

    @main.command("train-detector")
    @click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
                  help="Weights file to write (.pt); a <stem>.train.json report goes beside it.")
    @_training_data_options
    @click.option("--model", type=click.Choice(["yolov5n.yaml", "yolov5s.yaml"]), default="yolov5n.yaml",
                  show_default=True, help="Network definition (built from scratch; nothing is downloaded).")
    @click.option("--epochs", type=Bounded(1, 1000, integer=True), default=DETECTOR_RECIPE["epochs"], show_default=True)
    @click.option("--imgsz", type=Bounded(64, 1920, "px", integer=True), default=DETECTOR_RECIPE["imgsz"],
                  show_default=True, help="Training input size, px (multiple of 32).")
    @click.option("--batch", type=Bounded(1, 512, integer=True), default=DETECTOR_RECIPE["batch"], show_default=True)
    @click.option("--seed", type=Bounded(0, 2**32 - 1, integer=True), default=DETECTOR_RECIPE["seed"],
                  show_default=True, help="Training seed.")
    @click.option("--fraction", type=Bounded(0, 1, lo_open=True), default=1.0, show_default=True,
                  help="Share of the training images used.")
    @click.option("--init", "init_weights", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
                  help="Start from these ultralytics weights (a previous training stage) instead of random ones.")
    def train_detector_cmd(out, data, dataset_n, dataset_seed, model, epochs, imgsz, batch, seed, fraction,
                           init_weights) -> None:
        """Train the YOLOv5 person detector on twin renders (defaults: the shipped weights' recipe)."""
        from perception.errors import WeightsError
        from perception.training.yolo import DetectorTrainConfig, train_detector
        try:
            cfg = DetectorTrainConfig(model=model, epochs=epochs, imgsz=imgsz, batch=batch, seed=seed,
                                      fraction=fraction)
        except ValueError as err:
            raise click.UsageError(str(err)) from None
        if out.suffix != ".pt":
            raise click.UsageError(f"--out {out}: must end in .pt")
        with tempfile.TemporaryDirectory(prefix="twin_train_") as tmp:
            try:
                summary = train_detector(_dataset(data, dataset_n, dataset_seed, Path(tmp)), out, cfg, verbose=True,
                                         init_weights=init_weights)
            except WeightsError as err:
                raise _weights_error(err) from None
        m = summary["val_metrics"]
        click.echo(f"val precision {m['precision']:.3f}, recall {m['recall']:.3f}, mAP50 {m['map50']:.3f}, "
                   f"mAP50-95 {m['map50_95']:.3f}; {summary['weights_bytes'] / 1e6:.1f} MB written {out}")

    @main.command("train-box3d")
    @click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True,
                  help="Weights file to write (.pt); a <stem>.train.json report goes beside it.")
    @_training_data_options
    @click.option("--epochs", type=Bounded(1, 1000, integer=True), default=BOX3D_RECIPE["epochs"], show_default=True)
    @click.option("--dim-weight", type=Bounded(0, 100), default=BOX3D_RECIPE["w_dim"], show_default=True,
                  help="Loss weight of the dimension residual (the paper uses 0.6).")
    @click.option("--seed", type=Bounded(0, 2**32 - 1, integer=True), default=BOX3D_RECIPE["seed"], show_default=True)
    def train_box3d_cmd(out, data, dataset_n, dataset_seed, epochs, dim_weight, seed) -> None:
        """Train the 3D-box network (dimensions + MultiBin orientation) on twin crops."""
        import json

        from perception.training.box3d import train_box3d
        if out.suffix != ".pt":
            raise click.UsageError(f"--out {out}: must end in .pt")
        with tempfile.TemporaryDirectory(prefix="twin_train_") as tmp:
            summary = train_box3d([_dataset(data, dataset_n, dataset_seed, Path(tmp))], out, epochs=epochs,
                                  seed=seed, w_dim=dim_weight)
        click.echo(f"written {out}; val: {json.dumps(summary.get('val'))[:600]}")

    @main.command("eval-perception")
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
                  help="Output folder: results.json, frames.csv, detection_range.png.")
    @click.option("--seeds", type=Bounded(1, 100, integer=True), default=3, show_default=True,
                  help="Appearance seeds per lighting (0 … N−1; never used in training).")
    @click.option("--lighting", "lightings", type=click.Choice(["day", "dusk", "night"]), multiple=True,
                  help="Lighting(s) to test (repeat the option). Default: day, dusk and night.")
    @click.option("--seconds-per-range", type=Bounded(0.1, 60, "s"), default=5.0, show_default=True,
                  help="Time the pedestrian stands at each test range, s.")
    @click.option("--fps", type=Bounded(1, 60, "Hz"), default=15.0, show_default=True, help="Camera frame rate, Hz.")
    @click.option("--noise", type=Bounded(0, 50, "DN"), default=2.0, show_default=True,
                  help="Std of the Gaussian sensor noise added to each frame, digital numbers (0–255 scale).")
    @click.option("--detector", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="Detector weights (.pt ultralytics, .onnx YOLOv5/ultralytics export). Default: shipped.")
    @click.option("--backend", type=click.Choice(["auto", "ultralytics", "onnx"]), default="auto", show_default=True,
                  help="Detector runtime: auto (ultralytics for .pt, onnxruntime for .onnx); onnx with a .pt "
                       "exports it first (cached).")
    @click.option("--imgsz", type=Bounded(64, 1920, "px", integer=True), default=None,
                  help="Detector input size, px (default 416, the shipped model's).")
    @click.option("--box3d", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="3D-box network weights. Default: shipped.")
    @click.option("--no-tracker", is_flag=True, help="Report no tracked range (tracker off).")
    def eval_perception_cmd(out, seeds, lightings, seconds_per_range, fps, noise, detector, backend, imgsz, box3d,
                            no_tracker) -> None:
        """The paper's static test: one pedestrian at 5–25 m, detection rate and range errors per range."""
        from perception.errors import WeightsError
        from twin.scenarios.perception_eval import PerceptionEvalConfig, run_perception_eval
        from twin.sensors.perception import DEFAULT_IMGSZ, make_box3d, make_detector
        try:
            cfg = PerceptionEvalConfig(seconds_per_range=seconds_per_range, fps=fps, seeds=tuple(range(seeds)),
                                       lightings=tuple(lightings) or ("day", "dusk", "night"), noise_dn=noise)
        except ValueError as err:
            raise click.UsageError(str(err)) from None
        if imgsz is not None and imgsz % 32:
            raise click.UsageError(f"--imgsz {imgsz}: must be a multiple of 32")
        try:
            det = make_detector(detector, backend=backend, imgsz=imgsz or DEFAULT_IMGSZ)
            b3 = make_box3d(box3d)
        except (WeightsError, ValueError) as err:
            raise _weights_error(err) from None
        meta = {"detector": str(detector or "shipped"), "backend": backend, "imgsz": imgsz or DEFAULT_IMGSZ,
                "box3d": str(box3d or "shipped"), "tracker": not no_tracker}
        res = run_perception_eval(cfg, out, detector=det, box3d=b3, tracker=not no_tracker, meta=meta, progress=True)
        for lighting, entry in res["by_lighting"].items():
            parts = []
            for key, e in entry["per_range"].items():
                tr = e["tracked"]["rmse_pct"]
                parts.append(f"{key} m: recall {e['detection_rate']:.2f} prec {e['precision'] or 0:.2f} "
                             f"raw {e['raw_3d']['rmse_pct'] or float('nan'):.1f}% "
                             f"tracked {tr if tr is not None else float('nan'):.1f}%")
            click.echo(f"{lighting}: " + "; ".join(parts))
        click.echo(f"daylight targets met: {res['targets_met_daylight']}; written {out}/")

    @main.command("eval-realism")
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
                  help="Output folder: results.json, per_pedestrian.csv, worst_misses.png.")
    @click.option("--seeds", type=Bounded(1, 100, integer=True), default=3, show_default=True,
                  help="Appearance seeds (0 … N−1) of paper_static, crossing and occluded_child.")
    @click.option("--lighting", "lightings", type=click.Choice(["day", "dusk", "night"]), multiple=True,
                  help="Lighting(s) to render (repeat the option). Default: day, dusk and night.")
    @click.option("--source", "sources", type=click.Choice(["paper_static", "crossing", "occluded_child", "dataset"]),
                  multiple=True, help="Source(s) of pedestrians (repeat the option). Default: all four.")
    @click.option("--dataset-n", type=Bounded(1, 10_000, integer=True), default=60, show_default=True,
                  help="Images of the `twin dataset`-style sample, per lighting.")
    @click.option("--dataset-seed", type=Bounded(0, 2**32 - 1, integer=True), default=11, show_default=True,
                  help="Seed of the dataset sample.")
    @click.option("--static-fps", type=Bounded(1, 60, "Hz"), default=2.0, show_default=True,
                  help="Frame rate of paper_static (10 s: 2 s at each of 5, 10, 15, 20, 25 m), Hz.")
    @click.option("--moving-fps", type=Bounded(1, 60, "Hz"), default=5.0, show_default=True,
                  help="Frame rate of crossing and occluded_child, Hz.")
    @click.option("--detector", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
                  help="Detector: a TensorFlow Object Detection API .onnx (SSD), or any COCO / person "
                       "YOLOv5-ultralytics .pt or .onnx (person class used). Default: the shipped COCO "
                       "SSDLite-MobileNetV2 (real photographs only).")
    @click.option("--backend", type=click.Choice(["auto", "ultralytics", "onnx"]), default="auto", show_default=True,
                  help="YOLO runtime: auto (ultralytics for .pt, onnxruntime for .onnx); onnx with a .pt exports "
                       "it first (cached). SSD graphs always run on onnxruntime.")
    @click.option("--imgsz", type=Bounded(64, 1920, "px", integer=True), default=None,
                  help="YOLO input side, px (multiple of 32; default 416, or a fixed-shape ONNX model's own); "
                       "each window is resized to it. SSDLite: fixed 300.")
    def eval_realism_cmd(out, seeds, lightings, sources, dataset_n, dataset_seed, static_fps, moving_fps, detector,
                         backend, imgsz) -> None:
        """Realism check: how often a detector trained only on real photographs finds the twin's pedestrians."""
        from perception.errors import WeightsError
        from twin.scenarios.realism_eval import RealismEvalConfig, load_realism_detector, run_realism_eval
        try:
            cfg = RealismEvalConfig(seeds=tuple(range(seeds)), lightings=tuple(dict.fromkeys(lightings)) or
                                    ("day", "dusk", "night"), sources=tuple(dict.fromkeys(sources)) or
                                    ("paper_static", "crossing", "occluded_child", "dataset"),
                                    dataset_n=dataset_n, dataset_seed=dataset_seed, static_fps=static_fps,
                                    moving_fps=moving_fps)
        except ValueError as err:
            raise click.UsageError(str(err)) from None
        if imgsz is not None and imgsz % 32:
            raise click.BadParameter(f"{imgsz}: must be a multiple of 32; allowed range 64 ≤ x ≤ 1920 px",
                                     param_hint="'--imgsz'")
        if detector is None and (backend != "auto" or imgsz is not None):
            raise click.UsageError("--backend and --imgsz apply to a YOLO --detector; the default SSDLite runs "
                                   "on onnxruntime at its fixed 300 px input")
        try:
            det = load_realism_detector(detector, backend=backend, imgsz=imgsz)
        except (WeightsError, ValueError) as err:
            raise click.BadParameter(str(err), param_hint="'--detector'") from None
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

    @main.command("eval-real-photos")
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
                  help="Output folder: results.json and detections.png.")
    @click.option("--detector", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
                  help="Person detector .pt/.onnx (default: the shipped twin-trained YOLOv5n).")
    @click.option("--photos", type=click.Path(file_okay=False, exists=True, path_type=Path), default=None,
                  help="Also a folder of your own photographs: images/*.jpg|png with YOLO labels/*.txt "
                       "(class 0 = person).")
    @click.option("--imgsz", type=Bounded(64, 1920, "px", integer=True), default=416, show_default=True,
                  help="Detector input side, px (multiple of 32).")
    @click.option("--threshold", type=Bounded(0, 1, lo_open=True), default=0.3, show_default=True,
                  help="Score from which a detection counts (found, or a false box).")
    def eval_real_photos_cmd(out, detector, photos, imgsz, threshold) -> None:
        """Does a (twin-trained) detector carry over to real photographs? People found and false boxes."""
        from perception.detection.detector import load_detector
        from perception.errors import WeightsError
        from twin.scenarios.real_photos import run_real_photo_eval
        if imgsz % 32:
            raise click.BadParameter(f"{imgsz}: must be a multiple of 32; allowed range 64 ≤ x ≤ 1920 px",
                                     param_hint="'--imgsz'")
        path = detector or Path(__file__).resolve().parents[1] / "assets" / "weights" / "yolov5n_person.pt"
        try:
            det = load_detector(path, conf=min(0.05, threshold), imgsz=imgsz)
        except (WeightsError, ValueError) as err:
            raise click.BadParameter(str(err), param_hint="'--detector'") from None
        try:
            res = run_real_photo_eval(det, out, photos_dir=photos, threshold=threshold, detector_path=path)
        except ValueError as err:
            raise click.BadParameter(str(err), param_hint="'--photos'") from None
        parts = [f"{k}: {t['found']}/{t['persons']} found, {t['false_boxes']} false" for k, t in res["by_size"].items()]
        t = res["total"]
        click.echo(f"{t['found']} of {t['persons']} people found, {t['false_boxes']} false boxes (score ≥ "
                   f"{threshold}) — " + "; ".join(parts) + f"; written {out}/")

    @bench_group.command("perception")
    @click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="JSON file to write.")
    @click.option("--frames", type=Bounded(5, 10_000, integer=True), default=40, show_default=True,
                  help="Frames timed (paper static scene, rendered before timing).")
    @click.option("--imgsz", type=Bounded(64, 1920, "px", integer=True), default=None,
                  help="Detector input size, px (default 416).")
    @click.option("--detector", type=click.Path(dir_okay=False, path_type=Path), default=None,
                  help="Detector .pt weights (default: shipped).")
    def bench_perception_cmd(out, frames, imgsz, detector) -> None:
        """Per-frame latency of detector, 3D box and tracker; ONNX backend vs ultralytics predict."""
        from perception.errors import WeightsError
        from twin.artifacts import write_json_atomic
        from twin.bench.perception import bench_perception
        if imgsz is not None and imgsz % 32:
            raise click.UsageError(f"--imgsz {imgsz}: must be a multiple of 32")
        try:
            result = bench_perception(frames=frames, imgsz=imgsz, detector_weights=detector)
        except WeightsError as err:
            raise _weights_error(err) from None
        write_json_atomic(out, result)
        m = result["median_ms"]
        click.echo(f"per frame (median): detector {m['detector_ms']:.1f} ms, 3D {m['box3d_ms']:.1f} ms, ranging "
                   f"{m['ranging_ms']:.2f} ms, tracker {m['tracker_ms']:.2f} ms, total {m['total_ms']:.1f} ms "
                   f"(target ≤ {result['targets']['total_ms']:.0f}); ONNX {result['onnx_detect_ms']:.1f} ms vs "
                   f"ultralytics predict {result['baseline_ultralytics_predict_ms']:.1f} ms; written {out}")

    @bench_group.command("loop")
    @click.option("--out", type=click.Path(dir_okay=False, path_type=Path), required=True, help="JSON file to write.")
    @click.option("--camera-hz", "rates", type=Bounded(1, 60, "Hz"), multiple=True,
                  help="Camera rate(s) to run (repeat the option). Default: 10 and 15 Hz.")
    def bench_loop_cmd(out, rates) -> None:
        """Real-time factor of the camera-in-the-loop paper run, with a per-stage time breakdown."""
        from perception.errors import WeightsError
        from twin.artifacts import write_json_atomic
        from twin.bench.loop import bench_loop
        try:
            result = bench_loop(tuple(rates) or (10.0, 15.0))
        except WeightsError as err:
            raise _weights_error(err) from None
        write_json_atomic(out, result)
        parts = [f"{k} Hz: real-time factor {v['real_time_factor']:.2f}" for k, v in result["runs"].items()]
        click.echo("; ".join(parts) + f" (target ≥ {result['targets']['real_time_factor_10hz_cpu']} at 10 Hz on "
               f"CPU); truth-ranging baseline {result['baseline_truth_ranging']['real_time_factor']:.1f}; "
               f"written {out}")
