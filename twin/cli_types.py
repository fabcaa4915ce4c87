"""Click parameter types that reject bad numbers with the option's name and allowed range."""
from __future__ import annotations

import math

import click


class Bounded(click.ParamType):
    """A finite float (or int) within [lo, hi]; open ends exclude the bound. NaN and inf are refused."""

    def __init__(self, lo: float | None, hi: float | None, unit: str = "", lo_open: bool = False,
                 hi_open: bool = False, integer: bool = False) -> None:
        self.lo, self.hi, self.unit = lo, hi, unit
        self.lo_open, self.hi_open, self.integer = lo_open, hi_open, integer
        self.name = "integer" if integer else "float"

    def describe(self) -> str:
        parts = []
        if self.lo is not None:
            parts.append(f"{self.lo:g} {'<' if self.lo_open else '≤'} ")
        parts.append("x")
        if self.hi is not None:
            parts.append(f" {'<' if self.hi_open else '≤'} {self.hi:g}")
        return "".join(parts) + (f" {self.unit}" if self.unit else "")

    def get_metavar(self, param, ctx=None) -> str:  # noqa: D401 - click API
        return "INT" if self.integer else "FLOAT"

    def convert(self, value, param, ctx):
        try:
            v = int(value) if self.integer else float(value)
            if self.integer and isinstance(value, float) and value != int(value):
                raise ValueError
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not {'an integer' if self.integer else 'a number'}; "
                      f"allowed range {self.describe()}", param, ctx)
        ok = math.isfinite(v)
        if ok and self.lo is not None:
            ok = v > self.lo if self.lo_open else v >= self.lo
        if ok and self.hi is not None:
            ok = v < self.hi if self.hi_open else v <= self.hi
        if not ok:
            self.fail(f"{value!r} is outside the allowed range {self.describe()}", param, ctx)
        return v
