"""Test-side builder of YOLOv5-repository checkpoints (random weights, no download, no repository source).

It builds a network from a yolov5n-like model dict (width 0.25, depth 0.33, anchors P3–P5) with classes
whose ``__module__`` is ``models.yolo`` / ``models.common`` and whose attributes are the repository's
(``f``, ``i``, ``type``, ``np`` on every layer; ``yaml``, ``save``, ``names``, ``stride`` on the model;
``anchors`` (grid units), ``stride``, ``nc``, ``no``, ``nl``, ``na``, ``m``, ``inplace``, ``grid``,
``anchor_grid`` on ``Detect``), and saves it the way a release is saved: ``torch.save`` of a dict whose
``model`` is the half-precision network. While saving, fake ``models``, ``models.yolo`` and
``models.common`` modules sit in ``sys.modules`` (pickle looks classes up there); they are removed after.

Written independently of :mod:`perception.detection.yolov5_repo` (nothing imported from it), so a test
that loads these files checks the loader against the repository's layout, not against itself. The
forward pass here follows the 6.1 repository's form (grid without the −0.5 offset, in-place slices) and
exports to ONNX the way the repository's ``export.py`` does (one output ``[1, N, 5 + nc]``, metadata
``stride`` and ``names``).
"""
from __future__ import annotations

import contextlib
import copy
import math
import sys
import types
import warnings
from pathlib import Path, PurePosixPath

import numpy as np
import torch
from torch import nn

YOLOV5N = {
    "nc": 80, "depth_multiple": 0.33, "width_multiple": 0.25,
    "anchors": [[10, 13, 16, 30, 33, 23], [30, 61, 62, 45, 59, 119], [116, 90, 156, 198, 373, 326]],
    "backbone": [[-1, 1, "Conv", [64, 6, 2, 2]], [-1, 1, "Conv", [128, 3, 2]], [-1, 3, "C3", [128]],
                 [-1, 1, "Conv", [256, 3, 2]], [-1, 6, "C3", [256]], [-1, 1, "Conv", [512, 3, 2]],
                 [-1, 9, "C3", [512]], [-1, 1, "Conv", [1024, 3, 2]], [-1, 3, "C3", [1024]],
                 [-1, 1, "SPPF", [1024, 5]]],
    "head": [[-1, 1, "Conv", [512, 1, 1]], [-1, 1, "nn.Upsample", [None, 2, "nearest"]],
             [[-1, 6], 1, "Concat", [1]], [-1, 3, "C3", [512, False]],
             [-1, 1, "Conv", [256, 1, 1]], [-1, 1, "nn.Upsample", [None, 2, "nearest"]],
             [[-1, 4], 1, "Concat", [1]], [-1, 3, "C3", [256, False]],
             [-1, 1, "Conv", [256, 3, 2]], [[-1, 14], 1, "Concat", [1]], [-1, 3, "C3", [512, False]],
             [-1, 1, "Conv", [512, 3, 2]], [[-1, 10], 1, "Concat", [1]], [-1, 3, "C3", [1024, False]],
             [[17, 20, 23], 1, "Detect", ["nc", "anchors"]]],
}
"""The repository's ``models/yolov5n.yaml`` (7.0) as a dict."""


def _pad(k: int) -> int:
    return k // 2


class Conv(nn.Module):
    __module__ = "models.common"
    default_act = nn.SiLU()  # 7.0: one shared activation instance

    def __init__(self, c1, c2, k=1, s=1, p=None, g=1, act=True):
        super().__init__()
        self.conv = nn.Conv2d(c1, c2, k, s, _pad(k) if p is None else p, groups=g, bias=False)
        self.bn = nn.BatchNorm2d(c2)
        self.act = self.default_act if act is True else nn.Identity()

    def forward(self, x):
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    __module__ = "models.common"

    def __init__(self, c1, c2, shortcut=True, g=1, e=0.5):
        super().__init__()
        c_ = int(c2 * e)
        self.cv1 = Conv(c1, c_, 1, 1)
        self.cv2 = Conv(c_, c2, 3, 1, g=g)
        self.add = shortcut and c1 == c2

    def forward(self, x):
        out = self.cv2(self.cv1(x))
        return out + x if self.add else out


class C3(nn.Module):
    __module__ = "models.common"

    def __init__(self, c1, c2, n=1, shortcut=True, g=1, e=0.5):
        super().__init__()
        c_ = int(c2 * e)
        self.cv1 = Conv(c1, c_, 1, 1)
        self.cv2 = Conv(c1, c_, 1, 1)
        self.cv3 = Conv(2 * c_, c2, 1)
        self.m = nn.Sequential(*(Bottleneck(c_, c_, shortcut, g, e=1.0) for _ in range(n)))

    def forward(self, x):
        a = self.m(self.cv1(x))
        b = self.cv2(x)
        return self.cv3(torch.cat([a, b], dim=1))


class SPPF(nn.Module):
    __module__ = "models.common"

    def __init__(self, c1, c2, k=5):
        super().__init__()
        c_ = c1 // 2
        self.cv1 = Conv(c1, c_, 1, 1)
        self.cv2 = Conv(c_ * 4, c2, 1, 1)
        self.m = nn.MaxPool2d(kernel_size=k, stride=1, padding=k // 2)

    def forward(self, x):
        x = self.cv1(x)
        y1 = self.m(x)
        y2 = self.m(y1)
        y3 = self.m(y2)
        return self.cv2(torch.cat([x, y1, y2, y3], 1))


class Concat(nn.Module):
    __module__ = "models.common"

    def __init__(self, dimension=1):
        super().__init__()
        self.d = dimension

    def forward(self, x):
        return torch.cat(x, self.d)


class Detect(nn.Module):
    __module__ = "models.yolo"
    stride = None
    onnx_dynamic = False
    export = False

    def __init__(self, nc=80, anchors=(), ch=(), inplace=True):
        super().__init__()
        self.nc = nc
        self.no = nc + 5
        self.nl = len(anchors)
        self.na = len(anchors[0]) // 2
        self.grid = [torch.zeros(1)] * self.nl
        self.anchor_grid = [torch.zeros(1)] * self.nl
        self.register_buffer("anchors", torch.tensor(anchors).float().view(self.nl, -1, 2))
        self.m = nn.ModuleList(nn.Conv2d(x, self.no * self.na, 1) for x in ch)
        self.inplace = inplace

    def forward(self, x):
        z = []
        for i in range(self.nl):
            x[i] = self.m[i](x[i])
            bs, _, ny, nx = x[i].shape
            x[i] = x[i].view(bs, self.na, self.no, ny, nx).permute(0, 1, 3, 4, 2).contiguous()
            if not self.training:
                if self.grid[i].shape[2:4] != x[i].shape[2:4]:
                    self.grid[i], self.anchor_grid[i] = self._make_grid(nx, ny, i)
                y = x[i].sigmoid()
                y[..., 0:2] = (y[..., 0:2] * 2 - 0.5 + self.grid[i]) * self.stride[i]  # 6.1 form
                y[..., 2:4] = (y[..., 2:4] * 2) ** 2 * self.anchor_grid[i]
                z.append(y.view(bs, -1, self.no))
        if self.training:
            return x
        return torch.cat(z, 1) if self.export else (torch.cat(z, 1), x)

    def _make_grid(self, nx, ny, i):
        yv, xv = torch.meshgrid(torch.arange(ny), torch.arange(nx), indexing="ij")
        shape = 1, self.na, ny, nx, 2
        grid = torch.stack((xv, yv), 2).expand(shape).float()
        anchor_grid = (self.anchors[i].float() * self.stride[i].float()).view((1, self.na, 1, 1, 2)).expand(shape)
        return grid, anchor_grid


class DetectionModel(nn.Module):
    """7.0's name; :class:`Model` is 6.x's."""
    __module__ = "models.yolo"

    def __init__(self, cfg: dict, ch=3, nc=None):
        super().__init__()
        self.yaml = copy.deepcopy(cfg)
        ch = self.yaml["ch"] = self.yaml.get("ch", ch)
        if nc is not None:
            self.yaml["nc"] = nc
        self.model, self.save = _parse_model(copy.deepcopy(self.yaml), [ch])
        self.names = [str(i) for i in range(self.yaml["nc"])]
        self.inplace = True
        m = self.model[-1]
        s = 256
        m.stride = torch.tensor([s / x.shape[-2] for x in self.forward(torch.zeros(1, ch, s, s))])
        m.anchors /= m.stride.view(-1, 1, 1)
        self.stride = m.stride

    def forward(self, x):
        y = []
        for m in self.model:
            if m.f != -1:
                x = y[m.f] if isinstance(m.f, int) else [x if j == -1 else y[j] for j in m.f]
            x = m(x)
            y.append(x if m.i in self.save else None)
        return x

    def _apply(self, fn, *args, **kwargs):
        self = super()._apply(fn, *args, **kwargs)
        m = self.model[-1]
        m.stride = fn(m.stride)
        m.grid = list(map(fn, m.grid))
        m.anchor_grid = list(map(fn, m.anchor_grid))
        return self


class Model(DetectionModel):
    __module__ = "models.yolo"


_BLOCKS = {"Conv": Conv, "C3": C3, "SPPF": SPPF, "Concat": Concat, "Detect": Detect, "nn.Upsample": nn.Upsample}


def _divisible(x: float, divisor: int = 8) -> int:
    return int(math.ceil(x / divisor) * divisor)


def _parse_model(d: dict, ch: list[int]):
    gd, gw = d["depth_multiple"], d["width_multiple"]
    layers, save, c2 = [], [], ch[-1]
    for i, (f, n, name, args) in enumerate(d["backbone"] + d["head"]):
        block = _BLOCKS[name]
        args = [d[a] if a in ("nc", "anchors") else a for a in args]
        n = max(round(n * gd), 1) if n > 1 else n
        if block in (Conv, C3, SPPF):
            c1, c2 = ch[f], _divisible(args[0] * gw)
            args = [c1, c2, *args[1:]]
            if block is C3:
                args.insert(2, n)
                n = 1
        elif block is Concat:
            c2 = sum(ch[x] for x in f)
        elif block is Detect:
            args.append([ch[x] for x in f])
        else:
            c2 = ch[f]
        module = nn.Sequential(*(block(*args) for _ in range(n))) if n > 1 else block(*args)
        module.i, module.f = i, f
        module.type = f"{block.__module__}.{block.__qualname__}"
        module.np = sum(p.numel() for p in module.parameters())
        save.extend(x % i for x in ([f] if isinstance(f, int) else f) if x != -1)
        layers.append(module)
        if i == 0:
            ch = []
        ch.append(c2)
    return nn.Sequential(*layers), sorted(save)


def randomise(model: DetectionModel, seed: int = 0, obj_bias: float = 0.0, class_bias: dict | None = None) -> None:
    """Weights that respond to the image: He-normal convolutions, batch-norm statistics of noise images,
    head biases shifted (``obj_bias`` on every objectness, ``class_bias[c]`` on class ``c``)."""
    torch.manual_seed(seed)
    head = model.model[-1]
    outs = {id(c) for c in head.m}
    for m in model.modules():
        if isinstance(m, nn.Conv2d):
            if id(m) in outs:
                nn.init.normal_(m.weight, std=0.05)
            else:
                nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
        elif isinstance(m, nn.BatchNorm2d):
            m.reset_running_stats()
            m.momentum = None  # cumulative averages
    model.train()
    with torch.no_grad():
        g = torch.Generator().manual_seed(seed + 1)
        for _ in range(2):
            model(torch.rand(4, 3, 128, 128, generator=g))
        for conv in head.m:
            b = conv.bias.view(head.na, head.no)
            b[:, :4] = 0.0
            b[:, 4] = obj_bias
            b[:, 5:] = 0.0
            for c, v in (class_bias or {}).items():
                b[:, 5 + c] += v
    for m in model.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.momentum = 0.03
    model.eval()


@contextlib.contextmanager
def repository_modules():
    """``models``, ``models.yolo``, ``models.common`` in ``sys.modules`` while pickling, removed after."""
    names = ("models", "models.yolo", "models.common")
    saved = {n: sys.modules.get(n) for n in names}
    pkg, yolo, common = (types.ModuleType(n) for n in names)
    pkg.__path__ = []
    pkg.yolo, pkg.common = yolo, common
    for cls in (Detect, DetectionModel, Model):
        setattr(yolo, cls.__qualname__, cls)
    for cls in (Conv, Bottleneck, C3, SPPF, Concat):
        setattr(common, cls.__qualname__, cls)
    sys.modules.update({"models": pkg, "models.yolo": yolo, "models.common": common})
    try:
        yield
    finally:
        for n, mod in saved.items():
            if mod is None:
                sys.modules.pop(n, None)
            else:
                sys.modules[n] = mod


def build(nc: int = 80, names=None, model_class=Model, seed: int = 0, obj_bias: float = 0.0,
          class_bias: dict | None = None) -> DetectionModel:
    """A randomly initialised yolov5n-sized detection model (float32, eval)."""
    torch.manual_seed(seed)
    model = model_class(YOLOV5N, nc=nc)
    if names is not None:
        model.names = names
    model.nc = nc
    model.hyp = {"lr0": 0.01, "box": 0.05, "obj": 1.0, "cls": 0.5, "anchor_t": 4.0}
    randomise(model, seed, obj_bias, class_bias)
    return model


def save_release(model: DetectionModel, path, train_imgsz: int | None = None, extra: dict | None = None) -> Path:
    """``torch.save`` a checkpoint like a release: ``model`` in half precision, no optimiser, ``epoch`` -1."""
    opt = {"weights": "", "cfg": "models/yolov5n.yaml", "epochs": 300, "batch_size": 64,
           "save_dir": PurePosixPath("runs/train/exp")}
    if train_imgsz is not None:
        opt["imgsz"] = train_imgsz
    ckpt = {"epoch": -1, "best_fitness": None, "model": copy.deepcopy(model).half(), "ema": None, "updates": None,
            "optimizer": None, "opt": opt, "git": {"remote": "", "branch": "", "commit": ""},
            "date": "2022-11-22T00:00:00"}
    ckpt.update(extra or {})
    for p in ckpt["model"].parameters():
        p.requires_grad = False
    with repository_modules():
        torch.save(ckpt, str(path))
    return Path(path)


def export_onnx(model: DetectionModel, path, input_hw=(160, 160), dynamic: bool = False) -> Path:
    """The repository's ONNX export of ``model`` as saved (half weights → float32): output ``[1, N, 5 + nc]``,
    metadata ``stride`` and ``names``."""
    import onnx
    m = copy.deepcopy(model).half().float().eval()  # the very weights the checkpoint holds
    m.model[-1].export = True
    axes = {"images": {2: "height", 3: "width"}, "output0": {1: "anchors"}} if dynamic else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(m, (torch.zeros(1, 3, *input_hw),), str(path), dynamo=False, opset_version=17,
                          input_names=["images"], output_names=["output0"], dynamic_axes=axes)
    proto = onnx.load(str(path))
    for k, v in {"stride": int(max(m.stride)), "names": m.names}.items():
        prop = proto.metadata_props.add()
        prop.key, prop.value = k, str(v)
    onnx.save(proto, str(path))
    return Path(path)


def raw_output(model: DetectionModel, blob: np.ndarray) -> np.ndarray:
    """The float32 model's ``[1, N, 5 + nc]`` output for a ``[1, 3, H, W]`` blob (after the half round trip)."""
    m = copy.deepcopy(model).half().float().eval()
    with torch.no_grad():
        return m(torch.from_numpy(blob))[0].numpy()
