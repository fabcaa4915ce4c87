"""``twin label-real``, ``twin mine-negatives``, ``twin train-ssd``: the shipped SSDLite person detector's data and training.

The release recipe (``make weights-update``)::

    twin dataset --n 1200 --seed 5 --out runs/weights/ds5
    twin label-real --out runs/weights/real
    twin mine-negatives --data runs/weights/ds5 --out runs/weights/neg
    twin train-ssd --twin-data runs/weights/ds5 --real runs/weights/real --negatives runs/weights/neg \\
        --out assets/weights/ssdlite_person.onnx

Every option is checked before any work; outputs are written to a temporary folder or file first.
"""
from __future__ import annotations

import json
from pathlib import Path

import click

from twin.cli.options import Bounded, DatasetDir, InputPath, OutputFile, config_errors, out_dir_option, seed_option

ASSETS = Path(__file__).resolve().parents[2] / "assets"
DEFAULT_VIDEO = ASSETS / "real" / "vtest.avi"
"""The vendored real pedestrian video (``assets/real/SOURCE.md``)."""
DEFAULT_SSDLITE = ASSETS / "weights" / "ssdlite_mobilenet_v2_coco.onnx"
DEFAULT_SCENARIO = ASSETS / "ncap" / "OpenSCENARIO" / "NCAP" / "CA-FC_2026" / "CPNCO.xosc"
SSD_RECIPE = {"epochs": 3.0, "batch": 8, "lr": 3e-4, "seed": 0, "photo_repeat": 20.0, "negative_repeat": 2.0}
"""How the shipped SSDLite person detector was trained (the defaults of ``twin train-ssd``)."""


def _open_detector(path):
    """The ``--detector`` file on onnxruntime with a low score floor (every box from 0.05 counts)."""
    from perception.errors import WeightsError
    from twin.sensors.perception import make_detector
    try:
        return make_detector(path, backend="onnx", conf=0.05)
    except (WeightsError, ValueError) as err:
        raise click.BadParameter(" ".join(str(err).split()), param_hint="'--detector'") from None


def _threads() -> int:
    from perception.offline import usable_cpus
    return max(1, min(2, usable_cpus()))


@click.command("label-real")
@out_dir_option("Output folder (YOLO layout): images|labels/train (video frames 0–599 and the package "
                "photographs), images|labels/val (frames 600–794), manifest.json.", required=True)
@click.option("--video", type=InputPath(suffixes=(".avi", ".mp4", ".mkv")), default=DEFAULT_VIDEO, show_default=True,
              help="The real pedestrian video (768 × 576; its frames 0–599 train, 600–794 are held out).")
def label_real(out, video) -> None:
    """Label real imagery with the vendored COCO SSDLite: the pedestrian video's frames and package photographs."""
    from perception.detection.ssdlite import file_sha256
    from perception.training.video_labels import (HELD_OUT_FRAMES, TRAIN_FRAMES, VIDEO_SHA256, label_photos,
                                                  label_video)
    from twin.artifacts import atomic_output_dir
    sha = file_sha256(video)
    with atomic_output_dir(out) as tmp:
        train = label_video(video, DEFAULT_SSDLITE, tmp, TRAIN_FRAMES, "train", threads=_threads())
        held = label_video(video, DEFAULT_SSDLITE, tmp, HELD_OUT_FRAMES, "val", threads=_threads())
        photos = label_photos(DEFAULT_SSDLITE, tmp, "train", threads=_threads())
        if train["frames"] == 0:
            raise click.UsageError(f"'--video': {video} has no readable frame")
        manifest = {"video": str(video), "video_sha256": sha, "video_is_vendored": sha == VIDEO_SHA256,
                    "train_frames": train, "held_out_frames": held, **photos}
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    click.echo(f"train: {train['frames']} frames, {train['persons']} people ({train['ignore']} ignore regions); "
               f"held out: {held['frames']} frames, {held['persons']} people; photographs: "
               f"{len(photos['photos'])}; written {out}/")


@click.command("mine-negatives")
@out_dir_option("Output folder (YOLO layout): the NCAP parked-car frames in images|labels/train, "
                "mined.json (the --data frames with false boxes), ncap.json.", required=True)
@click.option("--data", type=DatasetDir(), required=True, help="A `twin dataset` folder to mine.")
@click.option("--scenario", "scenarios", type=InputPath(suffixes=(".xosc",)), multiple=True,
              help=f"NCAP scenario(s) with parked cars to render (repeat the option). Default: {DEFAULT_SCENARIO.name}.")
@click.option("--detector", type=InputPath(suffixes=(".pt", ".onnx")), default=None,
              help="The detector whose false boxes are mined (default: the previous release's YOLOv5n).")
@click.option("--min-false-score", type=Bounded(0, 1, lo_open=True), default=0.25, show_default=True,
              help="A --data frame is hard when its best false box scores at least this.")
def mine_negatives(out, data, scenarios, detector, min_false_score) -> None:
    """Hard negatives: NCAP parked-car renders at 4–44 m (true boxes only) and the dataset frames a detector errs on."""
    from twin.artifacts import atomic_output_dir
    from twin.scenarios.hard_negatives import mine_dataset, ncap_frames
    from twin.sensors.perception import PREVIOUS_DETECTOR
    path = detector or PREVIOUS_DETECTOR
    det = _open_detector(path)
    with atomic_output_dir(out) as tmp:
        ncap = [ncap_frames(sc, tmp, det, progress=True) for sc in (scenarios or (DEFAULT_SCENARIO,))]
        mined = mine_dataset(data, det, min_false_score)
        mined["data"] = str(data)
        mined["detector"] = str(path)
        (tmp / "mined.json").write_text(json.dumps(mined, indent=1) + "\n")
        (tmp / "ncap.json").write_text(json.dumps(ncap, indent=1, default=float) + "\n")
    n = sum(r["frames"] for r in ncap)
    click.echo(f"{n} NCAP frames; {len(mined['frames'])} of {mined['searched']} dataset frames with a false box "
               f"≥ {min_false_score}; written {out}/")


@click.command("train-ssd")
@click.option("--out", type=OutputFile((".onnx",)), required=True,
              help="Detector file to write (.onnx); a <stem>.train.json report goes beside it.")
@click.option("--twin-data", type=DatasetDir(), required=True, help="A `twin dataset` folder (train split).")
@click.option("--real", type=InputPath(folder=True, contents=("images/train", (".png", ".jpg"))), default=None,
              help="A `twin label-real` folder (real video frames and photographs).")
@click.option("--negatives", type=InputPath(folder=True), default=None,
              help="A `twin mine-negatives` folder (its NCAP frames, and its mined.json frames of --twin-data "
                   "used once more).")
@click.option("--epochs", type=Bounded(0.01, 100), default=SSD_RECIPE["epochs"], show_default=True)
@click.option("--batch", type=Bounded(1, 256, integer=True), default=SSD_RECIPE["batch"], show_default=True)
@click.option("--lr", type=Bounded(0, 1, lo_open=True), default=SSD_RECIPE["lr"], show_default=True,
              help="Peak learning rate (AdamW).")
@seed_option("Training seed.", default=SSD_RECIPE["seed"])
def train_ssd(out, twin_data, real, negatives, epochs, batch, lr, seed) -> None:
    """Fine-tune the vendored COCO SSDLite into the shipped person detector (twin renders + real imagery)."""
    from twin.cli.options import check_file
    check_file(out.with_suffix(".train.json"), "--out", (".json",))
    from perception.training.ssd import Source, SsdTrainConfig, train
    if negatives is not None and not (negatives / "mined.json").is_file():
        raise click.BadParameter(f"{str(negatives)!r} is not a `twin mine-negatives` folder (no mined.json)",
                                 param_hint="'--negatives'")
    with config_errors({"epochs": "--epochs", "batch": "--batch", "lr": "--lr", "seed": "--seed"}):
        cfg = SsdTrainConfig(epochs=float(epochs), batch=int(batch), lr=float(lr), seed=int(seed), threads=_threads())
    sources = [Source(Path(twin_data), "train", 1.0)]
    if negatives is not None:
        mined = json.loads((negatives / "mined.json").read_text()).get("frames", [])
        if mined:
            sources.append(Source(Path(twin_data), "train", 1.0, only=tuple(mined)))
        if (negatives / "images" / "train").is_dir() and any((negatives / "images" / "train").iterdir()):
            sources.append(Source(Path(negatives), "train", SSD_RECIPE["negative_repeat"]))
    if real is not None:
        from perception.training.yolo_data import list_images
        pairs = list_images(real, "train")
        video = tuple(p.stem for p, _ in pairs if not p.stem.startswith("photo_"))
        photos = tuple(p.stem for p, _ in pairs if p.stem.startswith("photo_"))
        if video:
            sources.append(Source(Path(real), "train", 1.0, real=True, only=video, scale_range=(0.9, 2.5)))
        if photos:
            sources.append(Source(Path(real), "train", SSD_RECIPE["photo_repeat"], real=True, only=photos,
                                  scale_range=(0.45, 1.1)))
    tmp = out.with_name(out.name + ".partial")
    report = train(sources, tmp, cfg, DEFAULT_SSDLITE, log=click.echo)
    tmp.replace(out)
    report["weights_path"] = str(out)
    from perception.detection.ssdlite import file_sha256
    report["sha256"] = file_sha256(out)
    out.with_suffix(".train.json").write_text(json.dumps(report, indent=1) + "\n")
    click.echo(f"{report['iterations']} iterations in {report['wall_s']:.0f} s; written {out}")


@click.command("eval-negatives")
@out_dir_option("Output folder: results.json and the rendered frames (YOLO layout).", required=True)
@click.option("--detector", type=InputPath(suffixes=(".pt", ".onnx")), default=None,
              help="Detector to test (default: the shipped one).")
@click.option("--scenario", type=InputPath(suffixes=(".xosc",)), default=DEFAULT_SCENARIO, show_default=True,
              help="NCAP scenario with parked cars.")
def eval_negatives(out, detector, scenario) -> None:
    """How much the parked cars of an NCAP scene look like people: best false score per range, day and night.

    The camera is put 5, 7, …, 45 m behind the nearest parked car and the child posed at 0.5, 2 and 3 s — places
    and times off the grid of ``twin mine-negatives`` (4, 6, …, 44 m; 0, 1.5, 2.5, 3.5 s). Target: below 0.25.
    """
    from twin.artifacts import atomic_output_dir
    from twin.scenarios.hard_negatives import ncap_frames
    from twin.sensors.perception import DEFAULT_DETECTOR
    path = detector or DEFAULT_DETECTOR
    det = _open_detector(path)
    with atomic_output_dir(out) as tmp:
        r = ncap_frames(scenario, tmp, det, ranges_m=tuple(float(x) for x in range(5, 46, 2)),
                        times_s=(0.5, 2.0, 3.0))
        worst = {light: max(v.values(), default=0.0) for light, v in r["false_by_range"].items()}
        r.update({"detector": str(path), "best_false_score": worst, "target": "< 0.25",
                  "met": all(v < 0.25 for v in worst.values())})
        (tmp / "results.json").write_text(json.dumps(r, indent=1, default=float) + "\n")
    click.echo("best false person score over 5–45 m: " + ", ".join(f"{k} {v:.3f}" for k, v in worst.items())
               + f" (target < 0.25: {'met' if r['met'] else 'not met'}); written {out}/")
