"""One way to refuse bad numbers: name the owner, the field and its allowed range."""
from __future__ import annotations

from controllers.common import check_ranges  # noqa: F401 (the one range check)


def check_rate_multiples(timestep_s: float, control_period_s: float, trace_period_s: float) -> None:
    """Refuse rates that are not nested: the control and trace periods must be integer multiples of the
    physics step, and the control period an integer multiple of the trace period."""
    for name, period, base, base_name in (("control_period_s", control_period_s, timestep_s, "timestep_s"),
                                          ("trace_period_s", trace_period_s, timestep_s, "timestep_s"),
                                          ("control_period_s", control_period_s, trace_period_s, "trace_period_s")):
        ratio = period / base
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"{name}={period} must be an integer multiple of {base_name}={base}")
