"""SSDLite-MobileNetV2 rebuilt in torch from the vendored COCO ONNX graph, at any input size.

The vendored ``ssdlite_mobilenet_v2_coco.onnx`` (TensorFlow Object Detection API, converted by tf2onnx)
cannot be fine-tuned as it is, and its conversion fixes the last feature map at 1 × 1. This module walks
the graph's convolutional part — from the normalised image (``Preprocessor/sub:0``) to the twelve box-
predictor convolutions — and runs it node by node in torch, with the graph's weights as parameters:

* ``Conv`` with TensorFlow's ``SAME`` padding recomputed for the actual input (the export's explicit
  pads only hold at 300 × 300), depthwise or dense;
* ``Clip`` (ReLU6), ``Add`` (the inverted residuals), the four unfused ``BatchNormalization`` nodes as
  fixed affine maps (their statistics are frozen: fine-tuning runs with batches of a few images);
* ``Reshape`` to ``[-1, C, 1, 1]`` — tf2onnx's trick for the 1 × 1 map at 300 px — is dropped.

:class:`SsdPersonNet` keeps only the *person* channel of the class head (one sigmoid score per
anchor) and the box encodings, per feature map. Anchors and the box coder are in
:mod:`perception.detection.ssd_anchors`.

Pure: no simulator import. Needs torch and onnx (training only; inference of a fine-tuned net runs from
its own ONNX export, :mod:`perception.detection.ssd_person`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

IMAGE_INPUT = "Preprocessor/sub:0"
"""The graph's normalised image tensor (NCHW, RGB scaled to [-1, 1])."""
N_LAYERS = 6
"""Feature maps with a box predictor (strides 16, 32, 64, 128, 256, 512 at the backbone's nominal sizes)."""
PERSON_CHANNEL = 1
"""Index of *person* among each anchor's class channels (0 is background; the vendored graph has two
channels per anchor, background and person, though its label map is COCO's)."""


def predictor_outputs() -> list[str]:
    """The twelve head tensors, (box encodings, class logits) per feature map, map 0 first."""
    out = []
    for k in range(N_LAYERS):
        out += [f"BoxPredictor_{k}/BoxEncodingPredictor/BiasAdd:0", f"BoxPredictor_{k}/ClassPredictor/BiasAdd:0"]
    return out


def same_pads(size: int, kernel: int, stride: int, dilation: int = 1) -> tuple[int, int]:
    """TensorFlow ``SAME`` padding (before, after) of one spatial axis."""
    eff = (kernel - 1) * dilation + 1
    out = math.ceil(size / stride)
    total = max((out - 1) * stride + eff - size, 0)
    return total // 2, total - total // 2


def _torch():
    import torch
    return torch


class GraphNodes:
    """The convolutional nodes of the ONNX graph between :data:`IMAGE_INPUT` and the head outputs."""

    def __init__(self, onnx_path) -> None:
        import onnx
        from onnx import numpy_helper
        model = onnx.load(str(onnx_path))
        g = model.graph
        self.init = {i.name: numpy_helper.to_array(i) for i in g.initializer}
        for n in g.node:   # constants folded into Constant nodes
            if n.op_type == "Constant":
                for a in n.attribute:
                    if a.name == "value":
                        self.init[n.output[0]] = numpy_helper.to_array(a.t)
        producer = {o: n for n in g.node for o in n.output}
        needed, stack = [], list(predictor_outputs())
        seen = set()
        while stack:
            name = stack.pop()
            if name in seen or name == IMAGE_INPUT or name in self.init:
                continue
            seen.add(name)
            node = producer.get(name)
            if node is None:
                raise ValueError(f"{onnx_path}: tensor {name!r} has no producer; not the SSDLite graph")
            needed.append(node)
            stack.extend(node.input)
        order = {id(n): i for i, n in enumerate(g.node)}
        self.nodes = sorted({id(n): n for n in needed}.values(), key=lambda n: order[id(n)])
        bad = {n.op_type for n in self.nodes} - {"Conv", "Clip", "Add", "Reshape", "BatchNormalization"}
        if bad:
            raise ValueError(f"{onnx_path}: unexpected ops {sorted(bad)} in the convolutional part")


def _attrs(node) -> dict:
    import onnx
    return {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}


def build_modules(onnx_path, graph: "GraphNodes | None" = None):
    """(torch ``nn.Module`` running the graph's convolutional part, the node program).

    The module's ``forward(x)`` takes the normalised NCHW image and returns a dict from each of
    :func:`predictor_outputs` to its tensor.
    """
    torch = _torch()
    nn = torch.nn
    F = torch.nn.functional
    graph = graph if graph is not None else GraphNodes(onnx_path)

    class _Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.convs = nn.ModuleDict()
            self.program = []   # (op, inputs, output, extra)
            self._bn = {}
            for i, node in enumerate(graph.nodes):
                a = _attrs(node)
                ins, out = list(node.input), node.output[0]
                if node.op_type == "Conv":
                    w = graph.init[ins[1]]
                    b = graph.init[ins[2]] if len(ins) > 2 else np.zeros(w.shape[0], np.float32)
                    group = int(a.get("group", 1))
                    conv = nn.Conv2d(w.shape[1] * group, w.shape[0], tuple(w.shape[2:]),
                                     stride=tuple(a.get("strides", (1, 1))), groups=group, bias=True)
                    with torch.no_grad():
                        conv.weight.copy_(torch.from_numpy(np.array(w, np.float32)))
                        conv.bias.copy_(torch.from_numpy(np.array(b, np.float32)))
                    key = f"c{i}"
                    self.convs[key] = conv
                    self.program.append(("conv", [ins[0]], out, key))
                elif node.op_type == "Clip":
                    lo = float(graph.init[ins[1]]) if len(ins) > 1 and ins[1] else 0.0
                    hi = float(graph.init[ins[2]]) if len(ins) > 2 and ins[2] else 6.0
                    self.program.append(("clip", [ins[0]], out, (lo, hi)))
                elif node.op_type == "Add":
                    self.program.append(("add", ins[:2], out, None))
                elif node.op_type == "Reshape":
                    self.program.append(("id", [ins[0]], out, None))
                else:   # BatchNormalization, frozen
                    gamma, beta, mean, var = (graph.init[n] for n in ins[1:5])
                    eps = float(a.get("epsilon", 1e-5))
                    scale = gamma / np.sqrt(var + eps)
                    shift = beta - mean * scale
                    key = f"bn{i}"
                    self.register_buffer(key + "_s", torch.from_numpy(scale.astype(np.float32)).view(1, -1, 1, 1))
                    self.register_buffer(key + "_b", torch.from_numpy(shift.astype(np.float32)).view(1, -1, 1, 1))
                    self.program.append(("bn", [ins[0]], out, key))

        def forward(self, x):
            env = {IMAGE_INPUT: x}
            for op, ins, out, extra in self.program:
                v = env[ins[0]]
                if op == "conv":
                    conv = self.convs[extra]
                    kh, kw = conv.kernel_size
                    sh, sw = conv.stride
                    ph = same_pads(int(v.shape[2]), kh, sh)
                    pw = same_pads(int(v.shape[3]), kw, sw)
                    if ph[0] == ph[1] and pw[0] == pw[1]:   # symmetric: the convolution's own padding
                        env[out] = F.conv2d(v, conv.weight, conv.bias, conv.stride, (ph[0], pw[0]), 1, conv.groups)
                    else:
                        v = F.pad(v, (pw[0], pw[1], ph[0], ph[1]))
                        env[out] = conv(v)
                elif op == "clip":
                    env[out] = torch.clamp(v, extra[0], extra[1])
                elif op == "add":
                    env[out] = v + env[ins[1]]
                elif op == "bn":
                    env[out] = v * getattr(self, extra + "_s") + getattr(self, extra + "_b")
                else:
                    env[out] = v
            return {k: env[k] for k in predictor_outputs()}

    return _Net()


def anchors_per_cell(onnx_path, graph: "GraphNodes | None" = None) -> list[int]:
    """Anchors per cell of each feature map, read off the head's box-encoding convolutions."""
    graph = graph if graph is not None else GraphNodes(onnx_path)
    per = {}
    for node in graph.nodes:
        for k in range(N_LAYERS):
            if node.op_type == "Conv" and node.output[0] == f"BoxPredictor_{k}/BoxEncodingPredictor/BiasAdd:0":
                per[k] = int(graph.init[node.input[1]].shape[0]) // 4
    return [per[k] for k in range(N_LAYERS)]


def make_person_net(onnx_path=None):
    """A :class:`SsdPersonNet` (torch module) initialised from the COCO SSDLite ONNX at ``onnx_path``."""
    torch = _torch()
    nn = torch.nn

    if onnx_path is None:
        onnx_path = Path(__file__).resolve().parents[2] / "assets" / "weights" / "ssdlite_mobilenet_v2_coco.onnx"
    graph = GraphNodes(onnx_path)          # parsed once for both
    body = build_modules(onnx_path, graph)
    apc = anchors_per_cell(onnx_path, graph)

    class SsdPersonNet(nn.Module):
        """The SSDLite with the head cut to the person channel.

        ``forward(x)`` takes the normalised image ``(N, 3, H, W)`` (RGB / 127.5 − 1) and returns
        ``(logits (N, A), box_encodings (N, A, 4))`` over all anchors, feature map 0 first, then cell
        (row-major), then the cell's anchors — the order of :func:`perception.detection.ssd_anchors.anchors`.
        """

        def __init__(self) -> None:
            super().__init__()
            self.body = body
            self.anchors_per_cell = apc
            keys = {op[2]: op[3] for op in body.program if op[0] == "conv"}
            for k, a in enumerate(apc):   # the person rows of each class conv only
                conv = body.convs[keys[f"BoxPredictor_{k}/ClassPredictor/BiasAdd:0"]]
                per_anchor = conv.out_channels // a
                rows = [j * per_anchor + PERSON_CHANNEL for j in range(a)]
                new = nn.Conv2d(conv.in_channels, a, 1, bias=True)
                with torch.no_grad():
                    new.weight.copy_(conv.weight[rows])
                    new.bias.copy_(conv.bias[rows])
                body.convs[keys[f"BoxPredictor_{k}/ClassPredictor/BiasAdd:0"]] = new

        def forward(self, x):
            outs = self.body(x)
            logits, boxes = [], []
            for k, a in enumerate(self.anchors_per_cell):
                b = outs[f"BoxPredictor_{k}/BoxEncodingPredictor/BiasAdd:0"]
                c = outs[f"BoxPredictor_{k}/ClassPredictor/BiasAdd:0"]
                n, _, h, w = b.shape
                boxes.append(b.permute(0, 2, 3, 1).reshape(n, h * w * a, 4))
                logits.append(c.permute(0, 2, 3, 1).reshape(n, h * w * a))
            return torch.cat(logits, 1), torch.cat(boxes, 1)

    return SsdPersonNet()
