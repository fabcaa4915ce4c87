"""Training and validation of the 3D box estimator on the twin's labelled data sets.

Data: ``DIR/images/{train,val}/NNNNNN.png`` with ``DIR/labels3d/{split}/NNNNNN.json`` (``camera``:
:meth:`perception.camera_model.PinholeCamera.to_dict`; ``objects``: the twin's ground-truth labels);
only objects flagged ``in_yolo`` are used.

Crops. At run time the crops come from a detector's boxes, so training crops are cut from the visible
box (``bbox_visible``) with jitter: each edge moves by up to ±``jitter_edge_frac`` of the box size and
the box is scaled by up to ±``jitter_scale_frac`` about its centre (kept inside the image). To make that
cheap, each object's box plus a ``context_frac`` margin is cut once into a patch at the crop's
resolution; every epoch the jittered crops are resampled from the patches with ``grid_sample``.
A horizontal flip (probability ``flip_prob``) mirrors the crop and maps ``alpha → wrap(π − alpha)``
(:func:`perception.box3d.multibin.flip_alpha`). Colour jitter: brightness, contrast, saturation, per-channel
gain, pixel noise.

Validation (the val split, crops by :func:`perception.box3d.net.crop_boxes` of the true visible box, no
augmentation): dimension MAE per axis (and height MAE per kind), orientation error of ``alpha``, and the
solver's range error — the distance from :meth:`perception.box3d.estimator.Box3DEstimator.solve` with the
predicted dimensions and yaw on the true visible box against the true ``distance_m``, for objects
5–25 m away with truncation < 0.05, as median |error| and RMS in % of range. Diagnostics split that by
kind and occlusion, and compare the true dimensions (yaw predicted, or true) and the class mean.

Optimiser: Adam with a cosine learning-rate decay (written out here, see :class:`_Adam`).

Determinism: all draws come from ``numpy.random.default_rng(seed)`` and ``torch.manual_seed(seed)``
(inside a forked torch RNG); with the same seed and thread count the weights are identical.
"""
from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from perception.box3d.estimator import FORMAT_TAG, Box3DEstimator
from perception.box3d.net import (
    Box3DNet,
    box3d_loss,
    count_parameters,
    crop_boxes,
    normalise_crops,
)
from controllers.common import wrap_angle
from perception.camera_model import PinholeCamera
from perception.box3d.multibin import MultiBin, flip_alpha

RANGE_EVAL_M = (5.0, 25.0)
MAX_TRUNCATION_EVAL = 0.05


@dataclass(frozen=True)
class Box3DTrainConfig:
    """Settings of :func:`train_box3d`.

    Attributes
    ----------
    epochs, seed, batch_size : int
        Passes over the training objects, seed of every draw, crops per step.
    lr, lr_final_frac : float
        Adam learning rate, decayed by a cosine to ``lr · lr_final_frac`` at the last step.
    crop_hw_px, widths, fc, n_bins : see :class:`perception.box3d.net.Box3DNet`.
    overlap_rad : float
        MultiBin overlap, rad.
    w_dim, w_orient : float
        Loss weights of the dimension and orientation terms (paper: 0.6, 0.4). With dimensions in metres
        the paper's 0.6 leaves the height barely learnt (20 epochs on the twin's set: mean predicted child
        height 1.42 m for a true 1.15 m); ``w_dim = 4`` gave 1.27 m and halved the children's range error,
        and is what the shipped weights used.
    jitter_edge_frac, jitter_scale_frac : float
        Box edge jitter (fraction of the box size) and scale jitter about the centre, uniform ±.
    context_frac : float
        Margin cut around each box for the jittered crops (fraction of the box size per side).
    flip_prob, colour_jitter, noise_std : float
        Horizontal flip probability; ± range of brightness / contrast / saturation factors; largest
        pixel noise standard deviation (0–1 intensity scale).
    num_threads : int
        torch CPU threads while training (restored afterwards).
    max_objects : int, optional
        Use only the first objects (for quick runs).
    solver_horizontal : {"sides", "center"}
        Solver variant stored as the estimator's run-time default.
    """

    epochs: int = 30
    seed: int = 0
    batch_size: int = 64
    lr: float = 1e-3
    lr_final_frac: float = 0.05
    crop_hw_px: tuple[int, int] = (64, 32)
    widths: tuple[int, ...] = (16, 32, 64, 128)
    fc: int = 256
    n_bins: int = 2
    overlap_rad: float = 0.1
    w_dim: float = 0.6
    w_orient: float = 0.4
    jitter_edge_frac: float = 0.05
    jitter_scale_frac: float = 0.08
    context_frac: float = 0.25
    flip_prob: float = 0.5
    colour_jitter: float = 0.3
    noise_std: float = 0.03
    num_threads: int = 1
    max_objects: int | None = None
    solver_horizontal: str = "sides"

    def __post_init__(self):
        checks = {"epochs": (self.epochs, 1, 10_000), "batch_size": (self.batch_size, 1, 4096),
                  "num_threads": (self.num_threads, 1, 256)}
        for name, (v, lo, hi) in checks.items():
            if not isinstance(v, int) or not lo <= v <= hi:
                raise ValueError(f"{name}={v!r}: allowed integers in [{lo}, {hi}]")
        fracs = {"lr": (self.lr, 0.0, 1.0), "lr_final_frac": (self.lr_final_frac, 0.0, 1.0),
                 "jitter_edge_frac": (self.jitter_edge_frac, 0.0, 0.2),
                 "jitter_scale_frac": (self.jitter_scale_frac, 0.0, 0.2),
                 "flip_prob": (self.flip_prob, 0.0, 1.0), "colour_jitter": (self.colour_jitter, 0.0, 0.9),
                 "noise_std": (self.noise_std, 0.0, 0.5), "w_dim": (self.w_dim, 0.0, 100.0),
                 "w_orient": (self.w_orient, 0.0, 100.0)}
        for name, (v, lo, hi) in fracs.items():
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name}={v!r}: allowed range [{lo}, {hi}]")
        if self.lr <= 0:
            raise ValueError(f"lr={self.lr!r}: allowed range (0, 1]")
        if not (self.jitter_edge_frac + self.jitter_scale_frac < self.context_frac <= 1.0):
            raise ValueError(f"context_frac={self.context_frac!r}: allowed range "
                             f"(jitter_edge_frac + jitter_scale_frac, 1]")
        if self.solver_horizontal not in ("sides", "center"):
            raise ValueError(f"solver_horizontal={self.solver_horizontal!r}: allowed 'sides' or 'center'")
        if self.max_objects is not None and (not isinstance(self.max_objects, int) or self.max_objects < 1):
            raise ValueError(f"max_objects={self.max_objects!r}: allowed None or integers ≥ 1")


# ---------------------------------------------------------------------------- data
def load_split(dataset_dir: Path, split: str) -> list[dict]:
    """Frames of one split that have ``in_yolo`` objects: ``{"image", "camera", "objects"}`` per frame.

    Raises
    ------
    FileNotFoundError
        When the split's ``labels3d`` folder is missing.
    """
    dataset_dir = Path(dataset_dir)
    lab_dir = dataset_dir / "labels3d" / split
    if not lab_dir.is_dir():
        raise FileNotFoundError(f"{lab_dir}: no labels3d folder for split {split!r}")
    frames = []
    for f in sorted(lab_dir.glob("*.json")):
        d = json.loads(f.read_text())
        objs = [o for o in d.get("objects", []) if o.get("in_yolo") and o.get("bbox_visible") is not None]
        if not objs:
            continue
        img = dataset_dir / "images" / split / (f.stem + ".png")
        if not img.is_file():
            raise FileNotFoundError(f"{img}: image of labels {f} is missing")
        frames.append({"image": img, "camera": PinholeCamera.from_dict(d["camera"]), "objects": objs})
    return frames


def _read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"{path}: cannot read the image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _build_patches(frames: list[dict], crop_hw_px: tuple[int, int], context_frac: float, max_objects=None):
    """Context patches at crop resolution, their spans and the targets of every object."""
    ch, cw = crop_hw_px
    hp, wp = round(ch * (1 + 2 * context_frac)), round(cw * (1 + 2 * context_frac))
    patches, spans, valid, alphas, dims, kinds = [], [], [], [], [], []
    for fr in frames:
        img = _read_rgb(fr["image"])
        H, W = img.shape[:2]
        for o in fr["objects"]:
            x1, y1, x2, y2 = (float(v) for v in o["bbox_visible"])
            bw, bh = max(x2 - x1, 1.0), max(y2 - y1, 1.0)
            xa, xb = math.floor(x1 - context_frac * bw), math.ceil(x2 + context_frac * bw)
            ya, yb = math.floor(y1 - context_frac * bh), math.ceil(y2 + context_frac * bh)
            region = img[max(ya, 0):min(yb, H), max(xa, 0):min(xb, W)]
            region = np.pad(region, ((max(0, -ya), max(0, yb - H)), (max(0, -xa), max(0, xb - W)), (0, 0)),
                            mode="edge")
            shrink = region.shape[0] > hp or region.shape[1] > wp
            patches.append(cv2.resize(region, (wp, hp), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR))
            # spans in box-normalised coordinates q = (x − x1)/bw
            spans.append([(xa - x1) / bw, (xb - x1) / bw, (ya - y1) / bh, (yb - y1) / bh])
            valid.append([(0 - x1) / bw, (W - x1) / bw, (0 - y1) / bh, (H - y1) / bh])
            alphas.append(float(o["alpha_rad"]))
            dims.append([float(v) for v in o["dimensions_hwl_m"]])
            kinds.append(o.get("kind", "adult"))
            if max_objects is not None and len(patches) >= max_objects:
                break
        if max_objects is not None and len(patches) >= max_objects:
            break
    if not patches:
        raise ValueError("no in_yolo objects with a visible box in the training split")
    return (torch.from_numpy(np.stack(patches)), np.array(spans), np.array(valid), np.array(alphas),
            np.array(dims), kinds)


def _augment(patches: torch.Tensor, spans: np.ndarray, valid: np.ndarray, idx: np.ndarray,
             rng: np.random.Generator, cfg: Box3DTrainConfig):
    """Jittered, maybe flipped, colour-jittered normalised crops of objects ``idx``; and the flip flags."""
    n = len(idx)
    ch, cw = cfg.crop_hw_px
    e, s = cfg.jitter_edge_frac, cfg.jitter_scale_frac
    q = np.array([0.0, 1.0, 0.0, 1.0])[None, :] + rng.uniform(-e, e, size=(n, 4))   # x0, x1, y0, y1
    scale = rng.uniform(1.0 - s, 1.0 + s, size=(n, 1))
    cx, cy = 0.5 * (q[:, 0] + q[:, 1]), 0.5 * (q[:, 2] + q[:, 3])
    hx, hy = 0.5 * (q[:, 1] - q[:, 0]) * scale[:, 0], 0.5 * (q[:, 3] - q[:, 2]) * scale[:, 0]
    v = valid[idx]
    x0, x1 = np.maximum(cx - hx, v[:, 0]), np.minimum(cx + hx, v[:, 1])
    y0, y1 = np.maximum(cy - hy, v[:, 2]), np.minimum(cy + hy, v[:, 3])
    x1, y1 = np.maximum(x1, x0 + 0.2), np.maximum(y1, y0 + 0.2)
    sp = spans[idx]
    ax = (x1 - x0) / (sp[:, 1] - sp[:, 0])
    bx = 2.0 * (0.5 * (x0 + x1) - sp[:, 0]) / (sp[:, 1] - sp[:, 0]) - 1.0
    ay = (y1 - y0) / (sp[:, 3] - sp[:, 2])
    by = 2.0 * (0.5 * (y0 + y1) - sp[:, 2]) / (sp[:, 3] - sp[:, 2]) - 1.0
    flip = rng.random(n) < cfg.flip_prob
    ax = np.where(flip, -ax, ax)
    theta = np.zeros((n, 2, 3), dtype=np.float32)
    theta[:, 0, 0], theta[:, 0, 2], theta[:, 1, 1], theta[:, 1, 2] = ax, bx, ay, by
    src = patches[torch.from_numpy(idx)].permute(0, 3, 1, 2).float().div_(255.0)
    grid = F.affine_grid(torch.from_numpy(theta), [n, 3, ch, cw], align_corners=False)
    x = F.grid_sample(src, grid, mode="bilinear", padding_mode="border", align_corners=False)
    # colour jitter
    c = cfg.colour_jitter
    bright = torch.from_numpy(rng.uniform(1 - c, 1 + c, (n, 1, 1, 1)).astype(np.float32))
    contrast = torch.from_numpy(rng.uniform(1 - c, 1 + c, (n, 1, 1, 1)).astype(np.float32))
    sat = torch.from_numpy(rng.uniform(1 - c, 1 + c, (n, 1, 1, 1)).astype(np.float32))
    gain = torch.from_numpy(rng.uniform(1 - c / 3, 1 + c / 3, (n, 3, 1, 1)).astype(np.float32))
    noise_std = torch.from_numpy(rng.uniform(0, cfg.noise_std, (n, 1, 1, 1)).astype(np.float32))
    noise = torch.from_numpy(rng.standard_normal((n, 3, ch, cw)).astype(np.float32))
    x = x * bright * gain
    grey = x.mean(dim=1, keepdim=True)
    x = grey + (x - grey) * sat
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    x = mean + (x - mean) * contrast
    x = (x + noise * noise_std).clamp_(0.0, 1.0)
    x8 = (x * 255.0).round_().to(torch.uint8).permute(0, 2, 3, 1)     # same quantisation as run time
    return normalise_crops(x8), flip


# ---------------------------------------------------------------------------- evaluation
def _range_stats(rel: np.ndarray) -> dict:
    rel = np.asarray(rel, dtype=float) * 100.0
    if rel.size == 0:
        return {"n": 0}
    a = np.abs(rel)
    return {"n": int(rel.size), "median_abs_pct": float(np.median(a)), "rms_pct": float(np.sqrt(np.mean(rel ** 2))),
            "bias_pct": float(np.mean(rel)), "p90_abs_pct": float(np.percentile(a, 90))}


def evaluate_box3d(estimator: Box3DEstimator, dataset_dirs: list[Path], split: str = "val",
                   range_m: tuple[float, float] = RANGE_EVAL_M, max_truncation: float = MAX_TRUNCATION_EVAL) -> dict:
    """Validation metrics of an estimator on the true visible boxes of ``split`` (see the module notes)."""
    rows = []
    for d in dataset_dirs:
        for fr in load_split(Path(d), split):
            img = _read_rgb(fr["image"])
            boxes = np.array([o["bbox_visible"] for o in fr["objects"]], dtype=float)
            dims, alpha, _ = estimator.predict_crops(crop_boxes(img, boxes, estimator.crop_hw_px))
            for o, b, dm, al in zip(fr["objects"], boxes, dims, alpha):
                rows.append((o, b, dm, float(al), fr["camera"]))
    if not rows:
        return {"n_objects": 0}
    true_dims = np.array([r[0]["dimensions_hwl_m"] for r in rows])
    pred_dims = np.array([r[2] for r in rows])
    kinds = np.array([r[0].get("kind", "adult") for r in rows])
    a_err = np.abs(np.array([wrap_angle(r[3] - r[0]["alpha_rad"]) for r in rows]))
    mb = estimator.multibin
    true_bin = np.argmax(mb.encode(np.array([r[0]["alpha_rad"] for r in rows]))[0], axis=1)
    pred_bin = np.argmax(mb.encode(np.array([r[3] for r in rows]))[0], axis=1)
    out = {
        "n_objects": len(rows),
        "dims_mae_m": dict(zip("hwl", np.mean(np.abs(pred_dims - true_dims), axis=0).tolist())),
        "height_mae_m_by_kind": {k: float(np.mean(np.abs(pred_dims[kinds == k, 0] - true_dims[kinds == k, 0])))
                                 for k in sorted(set(kinds))},
        "height_mean_pred_m_by_kind": {k: float(np.mean(pred_dims[kinds == k, 0])) for k in sorted(set(kinds))},
        "orientation_error_deg": {"mean": float(np.degrees(a_err.mean())),
                                  "median": float(np.degrees(np.median(a_err)))},
        "bin_accuracy": float(np.mean(true_bin == pred_bin)),
    }
    # range error on the subset
    sel = [r for r in rows if range_m[0] <= r[0]["distance_m"] <= range_m[1] and r[0]["truncation"] < max_truncation]
    mean_dims = np.asarray(estimator.mean_dims_hwl_m)
    variants = {"predicted": lambda r: (r[2], r[3]),
                "true_dims_pred_yaw": lambda r: (np.asarray(r[0]["dimensions_hwl_m"]), r[3]),
                "true_dims_true_yaw": lambda r: (np.asarray(r[0]["dimensions_hwl_m"]), r[0]["alpha_rad"]),
                "mean_dims_pred_yaw": lambda r: (mean_dims, r[3])}
    rng_out = {"range_m": list(range_m), "max_truncation": max_truncation, "default_horizontal": estimator.horizontal}
    occl = np.array([r[0].get("occlusion") or 0.0 for r in sel])
    kk = np.array([r[0].get("kind", "adult") for r in sel])
    for horizontal in ("sides", "center"):
        solver = copy.copy(estimator)
        solver.horizontal = horizontal
        res = {}
        for name, fn in variants.items():
            rel = []
            for r in sel:
                dm, al = fn(r)
                sol, _, _ = solver.solve(r[1], dm, float(al), r[4])
                rel.append(sol.distance_m / r[0]["distance_m"] - 1.0)
            rel = np.array(rel)
            entry = {"all": _range_stats(rel),
                     "occlusion_lt_0.1": _range_stats(rel[occl < 0.1]) if len(rel) else {"n": 0}}
            for k in sorted(set(kk)):
                entry[k] = _range_stats(rel[(kk == k)])
                entry[f"{k}_occlusion_lt_0.1"] = _range_stats(rel[(kk == k) & (occl < 0.1)])
            res[name] = entry
        rng_out[f"horizontal_{horizontal}"] = res
    out["range_error"] = rng_out
    return out


# ---------------------------------------------------------------------------- training
class _Adam:
    """Adam (Kingma & Ba 2015, bias-corrected, no weight decay) written out in plain tensor ops.

    Why not ``torch.optim.Adam``: torch's optimisers import ``torch._dynamo`` and with it triton on first
    use, and with this machine's torch build triton loaded after Mesa's EGL crashes the process. The twin
    now preloads triton (``twin/__init__.py``), but this keeps training usable in any process whatever its
    import order (a user script that imports dm_control first), and the shipped weights were trained
    with it (changing it would change them).
    """

    def __init__(self, params, lr: float, betas=(0.9, 0.999), eps: float = 1e-8):
        self.params = [p for p in params if p.requires_grad]
        self.lr, self.b1, self.b2, self.eps = lr, betas[0], betas[1], eps
        self.m = [torch.zeros_like(p) for p in self.params]
        self.v = [torch.zeros_like(p) for p in self.params]
        self.t = 0

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        self.t += 1
        c1, c2 = 1.0 - self.b1 ** self.t, 1.0 - self.b2 ** self.t
        for p, m, v in zip(self.params, self.m, self.v):
            if p.grad is None:
                continue
            g = p.grad
            m.mul_(self.b1).add_(g, alpha=1.0 - self.b1)
            v.mul_(self.b2).addcmul_(g, g, value=1.0 - self.b2)
            denom = (v / c2).sqrt_().add_(self.eps)
            p.addcdiv_(m, denom, value=-self.lr / c1)


def train_box3d(dataset_dirs: list[Path], out_path: Path, epochs: int = 30, seed: int = 0,
                config: Box3DTrainConfig | None = None, verbose: bool = False, evaluate: bool = True,
                **overrides) -> dict:
    """Train the 3D box network on the ``train`` splits, evaluate on ``val``, write the weights.

    Parameters
    ----------
    dataset_dirs : list of Path
        Data set folders (see the module notes); their train splits are pooled.
    out_path : Path
        Weights file to write (:meth:`perception.box3d.estimator.Box3DEstimator.save`); the metrics go next to it as
        ``<stem>.train.json``.
    epochs, seed : int
        Passes over the training objects; seed of every random draw.
    config : Box3DTrainConfig, optional
        Other settings (``epochs`` and ``seed`` here override it, as do ``**overrides``).
    verbose : bool
        Print one line per epoch.
    evaluate : bool
        Compute the validation metrics (on the val splits that exist).
    **overrides
        Any :class:`Box3DTrainConfig` field (e.g. ``w_dim=4.0``, ``crop_hw_px=(96, 48)``).

    Returns
    -------
    dict
        ``settings``, ``train`` (objects, mean dimensions, losses per epoch, seconds), ``param_count``,
        ``val`` (:func:`evaluate_box3d`) and the paths written.
    """
    base = asdict(config) if config is not None else {}
    base.update(overrides)
    base.update(epochs=epochs, seed=seed)
    for k in ("crop_hw_px", "widths"):
        if k in base:
            base[k] = tuple(base[k])
    cfg = Box3DTrainConfig(**base)
    dataset_dirs = [Path(d) for d in dataset_dirs]
    if not dataset_dirs:
        raise ValueError("dataset_dirs: allowed a non-empty list of data set folders")
    out_path = Path(out_path)
    t0 = time.perf_counter()

    frames = [fr for d in dataset_dirs for fr in load_split(d, "train")]
    patches, spans, valid, alphas, dims, kinds = _build_patches(frames, cfg.crop_hw_px, cfg.context_frac,
                                                                cfg.max_objects)
    n = len(alphas)
    mean_dims = dims.mean(axis=0)
    mb = MultiBin(cfg.n_bins, cfg.overlap_rad)
    t_prep = time.perf_counter() - t0

    prev_threads = torch.get_num_threads()
    torch.set_num_threads(cfg.num_threads)
    history = []
    try:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg.seed)
            rng = np.random.default_rng(cfg.seed)
            net = Box3DNet(cfg.n_bins, cfg.crop_hw_px, cfg.widths, cfg.fc)
            opt = _Adam(net.parameters(), lr=cfg.lr)
            total = cfg.epochs * math.ceil(n / cfg.batch_size)
            step = 0
            dres_all = torch.from_numpy((dims - mean_dims).astype(np.float32))
            for ep in range(cfg.epochs):
                net.train()
                order = rng.permutation(n)
                sums, count = {"loss": 0.0, "dims": 0.0, "conf": 0.0, "orient": 0.0}, 0
                for s0 in range(0, n, cfg.batch_size):
                    idx = order[s0:s0 + cfg.batch_size]
                    if len(idx) < 2 and n >= 2:      # BatchNorm needs two samples
                        continue
                    x, flip = _augment(patches, spans, valid, idx, rng, cfg)
                    a = np.where(flip, flip_alpha(alphas[idx]), alphas[idx])
                    conf_t, cs_t, mask_t = mb.encode(a)
                    orient, conf, dres = net(x)
                    loss, parts = box3d_loss(orient, conf, dres, torch.from_numpy(cs_t.astype(np.float32)),
                                             torch.from_numpy(conf_t.astype(np.float32)), torch.from_numpy(mask_t),
                                             dres_all[torch.from_numpy(idx)], cfg.w_dim, cfg.w_orient)
                    opt.zero_grad()
                    loss.backward()
                    # cosine decay from lr to lr·lr_final_frac
                    opt.lr = cfg.lr * (cfg.lr_final_frac + (1 - cfg.lr_final_frac)
                                       * 0.5 * (1 + math.cos(math.pi * step / total)))
                    opt.step()
                    step += 1
                    sums["loss"] += float(loss.detach()) * len(idx)
                    for k, v in parts.items():
                        sums[k] += v * len(idx)
                    count += len(idx)
                rec = {k: v / max(count, 1) for k, v in sums.items()}
                rec["epoch"] = ep + 1
                history.append(rec)
                if verbose:
                    print(f"epoch {ep + 1}/{cfg.epochs} loss {rec['loss']:.4f} dims {rec['dims']:.4f} "
                          f"conf {rec['conf']:.4f} orient {rec['orient']:.4f} "
                          f"({time.perf_counter() - t0:.0f} s)", flush=True)
        t_train = time.perf_counter() - t0 - t_prep
        settings = asdict(cfg)
        settings["crop_hw_px"], settings["widths"] = list(cfg.crop_hw_px), list(cfg.widths)
        est = Box3DEstimator(net, mean_dims_hwl_m=tuple(mean_dims), overlap_rad=cfg.overlap_rad,
                             horizontal=cfg.solver_horizontal)
        result = {
            "format": FORMAT_TAG,
            "settings": settings,
            "dataset_dirs": [str(d) for d in dataset_dirs],
            "param_count": count_parameters(net),
            "train": {"n_objects": int(n), "n_by_kind": {k: kinds.count(k) for k in sorted(set(kinds))},
                      "mean_dims_hwl_m": mean_dims.tolist(), "seconds_prep": t_prep, "seconds_train": t_train,
                      "history": history},
        }
        if evaluate:
            have_val = [d for d in dataset_dirs if (d / "labels3d" / "val").is_dir()]
            result["val"] = evaluate_box3d(est, have_val) if have_val else {"n_objects": 0}
    finally:
        torch.set_num_threads(prev_threads)
    est.metadata = {k: v for k, v in result.items() if k != "train"}
    est.metadata["train"] = {k: v for k, v in result["train"].items() if k != "history"}
    est.save(out_path)
    metrics_path = out_path.with_name(out_path.stem + ".train.json")
    result["weights_path"], result["metrics_path"] = str(out_path), str(metrics_path)
    metrics_path.write_text(json.dumps(result, indent=1))
    return result
