"""Reference paths of the lateral manoeuvres: the lane centre and an ISO 3888-1-style double lane change.

The double-lane-change course (ISO 3888-1, severe lane change; vehicle width ``b``):

| section | length | lane width | lane |
|---|---|---|---|
| 1 entry | 15 m | 1.1·b + 0.25 | original |
| 2 lane change | 30 m | — | — |
| 3 side lane | 25 m | 1.2·b + 0.25 | offset 3.5 m to the left |
| 4 lane change | 25 m | — | — |
| 5 exit | 15 m | 1.3·b + 0.25 | original |

The 3.5 m lateral offset is taken between the right-hand cone lines of sections 1 and 3, and section 5's
right-hand cones are in line with section 1's (assumed: our reading of the standard's figure; the
standard itself was not at hand). The reference path runs along each gated lane's centre line and
changes lanes on quintic curves (zero slope and curvature at both ends) across sections 2 and 4.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.vehicle.spec import WIDTH_M

SECTION_LENGTHS_M = (15.0, 30.0, 25.0, 25.0, 15.0)
"""Lengths of the course's five sections, m."""


def _quintic(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth step 10u³ − 15u⁴ + 6u⁵ on [0, 1] and its first two derivatives."""
    u = np.clip(u, 0.0, 1.0)
    return (10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5, 30 * u ** 2 - 60 * u ** 3 + 30 * u ** 4,
            60 * u - 180 * u ** 2 + 120 * u ** 3)


@dataclass(frozen=True)
class DoubleLaneChange:
    """The ISO 3888-1-style course on a straight road along +x.

    Parameters
    ----------
    start_x_m : float
        World x where section 1 begins, m.
    centre_y_m : float
        World y of section 1's lane centre, m.
    vehicle_width_m : float
        Width ``b`` the lane widths are computed from, m.
    offset_m : float
        Lateral offset of section 3, m (to the left).
    """

    start_x_m: float = 0.0
    centre_y_m: float = 0.0
    vehicle_width_m: float = WIDTH_M
    offset_m: float = 3.5

    @property
    def widths_m(self) -> tuple[float, float, float]:
        """Lane widths of sections 1, 3 and 5, m."""
        b = self.vehicle_width_m
        return 1.1 * b + 0.25, 1.2 * b + 0.25, 1.3 * b + 0.25

    @property
    def section_x_m(self) -> np.ndarray:
        """World x of the six section boundaries, m."""
        return self.start_x_m + np.concatenate([[0.0], np.cumsum(SECTION_LENGTHS_M)])

    @property
    def length_m(self) -> float:
        """Course length, m."""
        return float(sum(SECTION_LENGTHS_M))

    def gates(self) -> list[dict]:
        """The three gated lanes: name, x range and y range (cone lines), m."""
        w1, w3, w5 = self.widths_m
        right1 = self.centre_y_m - 0.5 * w1
        right3 = right1 + self.offset_m
        xs = self.section_x_m
        return [{"name": "section_1", "x0_m": float(xs[0]), "x1_m": float(xs[1]),
                 "y_lo_m": right1, "y_hi_m": right1 + w1},
                {"name": "section_3", "x0_m": float(xs[2]), "x1_m": float(xs[3]),
                 "y_lo_m": right3, "y_hi_m": right3 + w3},
                {"name": "section_5", "x0_m": float(xs[4]), "x1_m": float(xs[5]),
                 "y_lo_m": right1, "y_hi_m": right1 + w5}]

    def reference(self, x_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference path at world x: ``(y_m, heading_rad, curvature_1pm)`` (arrays or scalars)."""
        x = np.asarray(x_m, dtype=float)
        g = self.gates()
        c1, c3, c5 = [0.5 * (gate["y_lo_m"] + gate["y_hi_m"]) for gate in g]
        xs = self.section_x_m
        y = np.full_like(x, c1)
        dy = np.zeros_like(x)
        d2y = np.zeros_like(x)
        for (x0, x1, a, b) in ((xs[1], xs[2], c1, c3), (xs[3], xs[4], c3, c5)):
            length = x1 - x0
            s, ds, d2s = _quintic((x - x0) / length)
            active = x >= x0
            y = np.where(active, y + (b - a) * s, y)
            dy = dy + np.where((x >= x0) & (x <= x1), (b - a) * ds / length, 0.0)
            d2y = d2y + np.where((x >= x0) & (x <= x1), (b - a) * d2s / length ** 2, 0.0)
        heading = np.arctan(dy)
        curvature = d2y / (1.0 + dy * dy) ** 1.5
        return y, heading, curvature

    def cones(self) -> np.ndarray:
        """Cone positions (N×2, world x, y), every ≈ 3 m along each gate's two cone lines, m."""
        pts = []
        for gate in self.gates():
            n = max(2, int(math.ceil((gate["x1_m"] - gate["x0_m"]) / 3.0)) + 1)
            for x in np.linspace(gate["x0_m"], gate["x1_m"], n):
                pts += [(x, gate["y_lo_m"]), (x, gate["y_hi_m"])]
        return np.array(pts)
