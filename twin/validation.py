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
