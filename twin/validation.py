"""One way to refuse bad numbers: name the owner, the field and its allowed range."""
from __future__ import annotations

import math


def check_ranges(owner: str, obj, limits: dict[str, tuple[float, float]]) -> None:
    """Raise ``ValueError("{owner} {field}=…: allowed range [lo, hi]")`` for the first field of ``obj``
    that is not a finite number within its closed range."""
    for name, (lo, hi) in limits.items():
        v = getattr(obj, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not lo <= v <= hi:
            raise ValueError(f"{owner} {name}={v!r}: allowed range [{lo:g}, {hi:g}]")


def check_rate_multiples(timestep_s: float, control_period_s: float, trace_period_s: float) -> None:
    """Refuse rates that are not nested: the control and trace periods must be integer multiples of the
    physics step, and the control period an integer multiple of the trace period."""
    for name, period, base, base_name in (("control_period_s", control_period_s, timestep_s, "timestep_s"),
                                          ("trace_period_s", trace_period_s, timestep_s, "timestep_s"),
                                          ("control_period_s", control_period_s, trace_period_s, "trace_period_s")):
        ratio = period / base
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"{name}={period} must be an integer multiple of {base_name}={base}")
