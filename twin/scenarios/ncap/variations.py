"""``ParameterValueDistribution`` files: the concrete parameter sets of a logical scenario.

Read: ``Deterministic`` with ``DeterministicSingleParameterDistribution`` (``DistributionSet`` of ``Element``s,
``DistributionRange`` with ``stepWidth`` and ``Range`` limits, both ends included) and
``DeterministicMultiParameterDistribution`` / ``ValueSetDistribution`` (each ``ParameterValueSet`` one
combination of several parameters). The combinations are the cartesian product of the distributions in file
order (the first varies slowest). Anything else is a :class:`~twin.scenarios.ncap.errors.ScenarioError`.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

from twin.scenarios.ncap.errors import at
from twin.scenarios.ncap.xosc import _child, _kids, _one, parse_root

RANGE_TOLERANCE = 1e-9
"""Relative slack at the upper limit of a DistributionRange (10 + 5 × 10 reaches 60 exactly)."""


@dataclass(frozen=True)
class Variation:
    """A variation file: its base scenario and the parameter combinations, in file order."""

    path: Path
    scenario_file: Path
    combinations: tuple[dict, ...]
    parameters: tuple[str, ...]


def is_variation(path: Path) -> bool:
    """Whether ``path`` holds a ``ParameterValueDistribution`` (raises ScenarioError for a non-OpenSCENARIO file)."""
    return parse_root(Path(path)).find("ParameterValueDistribution") is not None


def _fmt(v: float) -> str:
    return f"{v:.10g}"


def read_variation(path: Path) -> Variation:
    """The :class:`Variation` of a ``ParameterValueDistribution`` file.

    Raises
    ------
    ScenarioError
    """
    path = Path(path).resolve()
    root = parse_root(path)
    _kids(root, "FileHeader", "ParameterValueDistribution")
    pvd = _one(root, "ParameterValueDistribution", "FileHeader")
    sf = _one(pvd, "ScenarioFile", "Deterministic")
    base = (path.parent / sf.get("filepath")).resolve()
    det = _one(pvd, "Deterministic", "ScenarioFile")
    axes: list[list[dict]] = []
    names: list[str] = []
    for d in _kids(det, "DeterministicSingleParameterDistribution", "DeterministicMultiParameterDistribution"):
        if d.tag == "DeterministicSingleParameterDistribution":
            name = d.get("parameterName")
            dist = _child(d, ("DistributionSet", "DistributionRange"))
            if dist.tag == "DistributionSet":
                values = [e.get("value") for e in _kids(dist, "Element")]
            else:
                rng = _child(dist, ("Range",))
                try:
                    lo, hi, step = float(rng.get("lowerLimit")), float(rng.get("upperLimit")), float(dist.get("stepWidth"))
                except (TypeError, ValueError):
                    raise at(dist, "DistributionRange needs numeric stepWidth, lowerLimit, upperLimit") from None
                if not (math.isfinite(lo) and math.isfinite(hi) and step > 0 and hi >= lo):
                    raise at(dist, f"DistributionRange {lo}..{hi} step {step}: needs step > 0 and upper ≥ lower")
                n = int(math.floor((hi - lo) / step + RANGE_TOLERANCE)) + 1
                values = [_fmt(lo + i * step) for i in range(n)]
            if not values:
                raise at(dist, f"parameter {name!r}: no values")
            axes.append([{name: v} for v in values])
            names.append(name)
        else:
            vsd = _child(d, ("ValueSetDistribution",))
            sets = []
            for pvs in _kids(vsd, "ParameterValueSet"):
                sets.append({pa.get("parameterRef"): pa.get("value") for pa in _kids(pvs, "ParameterAssignment")})
            if not sets:
                raise at(vsd, "ValueSetDistribution without a ParameterValueSet")
            axes.append(sets)
            names.extend(n for n in sets[0] if n not in names)
    dup = [n for n in set(names) if names.count(n) > 1]
    if dup:
        raise at(det, f"parameter(s) {sorted(dup)} varied twice")
    combos = tuple({k: v for part in combo for k, v in part.items()} for combo in itertools.product(*axes))
    return Variation(path, base, combos, tuple(names))
