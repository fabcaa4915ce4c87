"""Fine-tuning the COCO SSDLite person detector on twin renders, real video frames and hard negatives.

Start: the vendored COCO SSDLite-MobileNetV2 (real photographs only), rebuilt in torch by
:mod:`perception.detection.ssd_net` and cut to its person channel. Data: any number of YOLO-layout folders
(:mod:`perception.training.yolo_data`; class 0 person, class 1 ignore), each with a repeat factor.

Recipe (defaults of :class:`SsdTrainConfig`):

* each sample is letterboxed to the detector's input (:data:`perception.detection.ssd_person.INPUT_HW_PX`),
  scaled by a random factor (per source: real video frames are zoomed in, photographs of one large
  person zoomed out), cut to a ``crop_hw_px`` window (default the whole input, so the deep feature maps
  have their inference sizes) that holds a person where the image has one, flipped half the time, with brightness / contrast / saturation jitter;
* anchors (:mod:`perception.detection.ssd_anchors`, pixel sizes as at 300 px) match a person when their
  IoU is ≥ 0.5, and each person also takes its best ``force_top_k`` anchors above IoU 0.2 (people 30 px
  tall are smaller than every anchor); anchors below IoU 0.4 are background unless an ignore region
  covers their centre;
* loss: binary cross-entropy on all positives and the hardest negatives (3 per positive, at least
  ``min_negatives`` per image — the original SSD's hard-negative mining, which keeps its scores
  calibrated), plus smooth-L1 on the positives' box encodings, both per positive;
* AdamW, linear warm-up then cosine decay, the first ``frozen_convs`` convolutions frozen.

Deterministic for a seed on one machine and thread count. Pure: no simulator import.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from perception.detection import ssd_anchors
from perception.training.yolo_data import list_images, read_yolo_boxes


@dataclass
class SsdTrainConfig:
    """Settings of one fine-tuning run (see the module docstring)."""

    epochs: float = 3.0
    batch: int = 8
    lr: float = 3e-4
    weight_decay: float = 1e-4
    warmup_iters: int = 40
    crop_hw_px: tuple[int, int] = (352, 640)
    scale_range: tuple[float, float] = (0.75, 1.35)
    frozen_convs: int = 16
    force_top_k: int = 3
    pos_iou: float = 0.5
    neg_iou: float = 0.4
    neg_per_pos: int = 3
    min_negatives: int = 16
    box_weight: float = 1.0
    seed: int = 0
    threads: int = 2

    def __post_init__(self) -> None:
        if not 0 < self.epochs <= 100:
            raise ValueError(f"epochs={self.epochs!r}: allowed range (0, 100]")
        if not 1 <= self.batch <= 256:
            raise ValueError(f"batch={self.batch!r}: allowed range [1, 256]")
        if not 0 < self.lr <= 1:
            raise ValueError(f"lr={self.lr!r}: allowed range (0, 1]")


@dataclass
class Source:
    """One YOLO-layout folder: its split, how often each image is used per epoch, and whether it is real."""

    path: Path
    split: str = "train"
    repeat: float = 1.0
    real: bool = False
    only: tuple = field(default_factory=tuple)
    """Image stems to use (empty: all)."""
    scale_range: tuple | None = None
    """Random zoom range on top of the letterbox fit (None: the config's ``scale_range``)."""


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    x0 = np.maximum(a[:, None, 0], b[None, :, 0])
    y0 = np.maximum(a[:, None, 1], b[None, :, 1])
    x1 = np.minimum(a[:, None, 2], b[None, :, 2])
    y1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    aa = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    ab = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / np.maximum(aa[:, None] + ab[None] - inter, 1e-9)


def match(anchors_cxcywh: np.ndarray, persons: np.ndarray, ignore: np.ndarray, cfg: SsdTrainConfig):
    """Per-anchor targets: label (1 person, 0 background, −1 ignored) and box encodings ``(A, 4)``."""
    n = len(anchors_cxcywh)
    label = np.zeros(n, np.int64)
    enc = np.zeros((n, 4), np.float32)
    axy = ssd_anchors.to_xyxy(anchors_cxcywh)
    if len(ignore):
        cx, cy = anchors_cxcywh[:, 0:1], anchors_cxcywh[:, 1:2]
        inside = ((cx >= ignore[None, :, 0]) & (cx <= ignore[None, :, 2])
                  & (cy >= ignore[None, :, 1]) & (cy <= ignore[None, :, 3])).any(1)
        label[inside] = -1
    if len(persons):
        iou = _iou(axy, persons)
        best = iou.argmax(1)
        bi = iou[np.arange(n), best]
        label[(bi >= cfg.neg_iou) & (bi < cfg.pos_iou) & (label == 0)] = -1
        pos = bi >= cfg.pos_iou
        for j in range(len(persons)):   # each person's best anchors, even when small
            top = np.argsort(-iou[:, j])[:cfg.force_top_k]
            top = top[iou[top, j] >= 0.2]
            if len(top) == 0:
                top = np.array([int(iou[:, j].argmax())])
            pos[top] = True
            best[top] = j
        label[pos] = 1
        enc[pos] = ssd_anchors.encode(persons[best[pos]], anchors_cxcywh[pos]).astype(np.float32)
    return label, enc


class Sampler:
    """Augmented training crops with their anchor targets."""

    def __init__(self, sources: list[Source], input_hw: tuple[int, int], cfg: SsdTrainConfig) -> None:
        self.cfg = cfg
        self.input_hw = input_hw
        self.items = []
        self.counts = {"malformed": 0}
        for src in sources:
            pairs = list_images(src.path, src.split)
            if src.only:
                keep = set(src.only)
                pairs = [p for p in pairs if p[0].stem in keep]
            if not pairs:
                raise ValueError(f"{src.path}: no images in images/{src.split}")
            for img, lab in pairs:
                self.items.append((img, lab, src.scale_range or cfg.scale_range, src.repeat))
        self.anchors = ssd_anchors.anchors(cfg.crop_hw_px)

    def epoch_order(self, rng: np.random.Generator) -> list[int]:
        """Indices of one epoch: each item ``repeat`` times (fractions drawn), shuffled."""
        idx = []
        for i, (_, _, _, rep) in enumerate(self.items):
            k = int(math.floor(rep)) + (1 if rng.random() < rep - math.floor(rep) else 0)
            idx += [i] * k
        rng.shuffle(idx)
        return idx

    def sample(self, i: int, rng: np.random.Generator):
        """(normalised CHW float32 crop, labels (A,), encodings (A, 4))."""
        img_path, lab_path, (lo, hi), _ = self.items[i]
        bgr = cv2.imread(str(img_path))
        if bgr is None:
            raise ValueError(f"{img_path}: cannot read the image")
        rgb = bgr[:, :, ::-1]
        h, w = rgb.shape[:2]
        persons, ignore = read_yolo_boxes(lab_path, w, h, self.counts)
        H, W = self.input_hw
        s = min(H / h, W / w) * math.exp(rng.uniform(math.log(lo), math.log(hi)))
        nw, nh = max(1, int(round(w * s))), max(1, int(round(h * s)))
        img = cv2.resize(np.ascontiguousarray(rgb), (nw, nh), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
        persons, ignore = persons * s, ignore * s
        ch, cw = self.cfg.crop_hw_px
        # crop origin: around a random person when there is one, else anywhere
        if len(persons) and rng.random() < 0.85:
            b = persons[int(rng.integers(len(persons)))]
            cx = 0.5 * (b[0] + b[2]) + rng.uniform(-0.4, 0.4) * cw
            cy = 0.5 * (b[1] + b[3]) + rng.uniform(-0.3, 0.3) * ch
            x0, y0 = int(round(cx - cw / 2)), int(round(cy - ch / 2))
        else:
            x0 = int(rng.integers(min(0, nw - cw), max(0, nw - cw) + 1))
            y0 = int(rng.integers(min(0, nh - ch), max(0, nh - ch) + 1))
        crop = np.full((ch, cw, 3), 127, np.uint8)
        sx0, sy0 = max(0, x0), max(0, y0)
        sx1, sy1 = min(nw, x0 + cw), min(nh, y0 + ch)
        if sx1 > sx0 and sy1 > sy0:
            crop[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = img[sy0:sy1, sx0:sx1]

        def shift(boxes):
            if not len(boxes):
                return boxes.reshape(-1, 4)
            b = boxes - [x0, y0, x0, y0]
            c = b.copy()
            c[:, [0, 2]] = c[:, [0, 2]].clip(0, cw)
            c[:, [1, 3]] = c[:, [1, 3]].clip(0, ch)
            area0 = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
            area1 = (c[:, 2] - c[:, 0]) * (c[:, 3] - c[:, 1])
            return c, area1 / np.maximum(area0, 1e-9)

        new_p, new_i = np.zeros((0, 4)), np.zeros((0, 4))
        if len(persons):
            c, frac = shift(persons)
            keep = frac >= 0.6
            new_p = c[keep]
            new_i = c[(~keep) & (frac > 0.0)]
        if len(ignore):
            c, frac = shift(ignore)
            new_i = np.concatenate([new_i, c[frac > 0.0]])
        if rng.random() < 0.5:
            crop = crop[:, ::-1]
            for arr in (new_p, new_i):
                if len(arr):
                    arr[:, [0, 2]] = cw - arr[:, [2, 0]]
        x = crop.astype(np.float32)
        x = (x - 127.5) * rng.uniform(0.75, 1.25) + 127.5 + rng.uniform(-25, 25)   # contrast, brightness
        grey = x.mean(2, keepdims=True)
        x = grey + (x - grey) * rng.uniform(0.6, 1.3)                                # saturation
        x = np.clip(x, 0, 255) / 127.5 - 1.0
        label, enc = match(self.anchors, new_p, new_i, self.cfg)
        return np.ascontiguousarray(x.transpose(2, 0, 1), np.float32), label, enc


def ssd_loss(logits, boxes, labels, encs, cfg: SsdTrainConfig):
    """(total, classification, box) losses of a batch, per positive (module docstring)."""
    import torch
    import torch.nn.functional as F
    pos = labels == 1
    neg = labels == 0
    n_pos = pos.sum(1)
    bce = F.binary_cross_entropy_with_logits(logits, pos.float(), reduction="none")
    neg_loss = bce.masked_fill(~neg, -1.0)
    k = torch.clamp(n_pos * cfg.neg_per_pos, min=cfg.min_negatives)
    order = neg_loss.sort(1, descending=True)[0]
    thr = order.gather(1, (k - 1).clamp(max=order.shape[1] - 1)[:, None])
    hard = neg & (neg_loss >= thr)
    denom = torch.clamp(n_pos.sum().float(), min=1.0)
    cls = (bce * (pos | hard).float()).sum() / denom
    box = F.smooth_l1_loss(boxes[pos], encs[pos], beta=0.11, reduction="sum") / denom if pos.any() else logits.sum() * 0
    return cls + cfg.box_weight * box, cls, box


def train(sources: list[Source], out_onnx: Path, cfg: SsdTrainConfig, init_onnx: Path, log=print) -> dict:
    """Fine-tune from ``init_onnx`` (the COCO SSDLite graph) and write the person detector ONNX to ``out_onnx``.

    Returns the training report (settings, data, per-epoch losses, wall time).
    """
    import torch
    from perception.detection.ssd_net import make_person_net
    from perception.detection.ssd_person import INPUT_HW_PX, export_person_onnx
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    rng = np.random.default_rng(cfg.seed)
    net = make_person_net(init_onnx)
    convs = list(net.body.convs.values())
    for c in convs[:cfg.frozen_convs]:
        for p in c.parameters():
            p.requires_grad_(False)
    sampler = Sampler(sources, INPUT_HW_PX, cfg)
    params = [p for p in net.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    per_epoch = len(sampler.epoch_order(np.random.default_rng(0)))
    total_iters = max(1, int(round(cfg.epochs * per_epoch / cfg.batch)))

    def lr_at(it: int) -> float:
        if it < cfg.warmup_iters:
            return cfg.lr * (it + 1) / cfg.warmup_iters
        p = (it - cfg.warmup_iters) / max(1, total_iters - cfg.warmup_iters)
        return cfg.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * p)))

    net.train()
    t0 = time.perf_counter()
    it, history, queue = 0, [], []
    run = {"loss": 0.0, "cls": 0.0, "box": 0.0, "n": 0}
    while it < total_iters:
        if not queue:
            queue = sampler.epoch_order(rng)
        idx, queue = queue[:cfg.batch], queue[cfg.batch:]
        batch = [sampler.sample(i, rng) for i in idx]
        x = torch.from_numpy(np.stack([b[0] for b in batch]))
        lab = torch.from_numpy(np.stack([b[1] for b in batch]))
        enc = torch.from_numpy(np.stack([b[2] for b in batch]))
        for g in opt.param_groups:
            g["lr"] = lr_at(it)
        logits, boxes = net(x)
        loss, cls, box = ssd_loss(logits, boxes, lab, enc, cfg)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 10.0)
        opt.step()
        it += 1
        run["loss"] += float(loss)
        run["cls"] += float(cls)
        run["box"] += float(box)
        run["n"] += 1
        if it % 25 == 0 or it == total_iters:
            n = run["n"]
            rec = {"iter": it, "epoch": round(it * cfg.batch / per_epoch, 3), "loss": run["loss"] / n,
                   "cls": run["cls"] / n, "box": run["box"] / n, "lr": lr_at(it - 1),
                   "wall_s": round(time.perf_counter() - t0, 1)}
            history.append(rec)
            log(json.dumps(rec))
            run = {"loss": 0.0, "cls": 0.0, "box": 0.0, "n": 0}
    net.eval()
    export_person_onnx(net, out_onnx)
    return {"settings": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
            "init": str(init_onnx), "sources": [{"path": str(s.path), "split": s.split, "repeat": s.repeat,
                                                  "real": s.real, "only": len(s.only),
                                                  "scale_range": list(s.scale_range or cfg.scale_range)} for s in sources],
            "images": len(sampler.items), "samples_per_epoch": per_epoch, "iterations": total_iters,
            "malformed_label_rows": sampler.counts["malformed"], "history": history,
            "wall_s": round(time.perf_counter() - t0, 1)}
