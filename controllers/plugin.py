"""Bring your own longitudinal controller: ``--controller module:factory``.

A factory is any callable reachable as ``module:name`` (``name`` may be dotted, e.g. ``pkg.mod:Class.make``).
It is called once per run with the run's :class:`~controllers.longitudinal.LongitudinalConfig` (gains, stop
distance, wheel radius, output type) and returns a controller with the paper controller's interface::

    controller.update(measurement, ego_speed_mps, time_s) -> LongitudinalOutput | DbwCommand

``measurement`` is a :class:`~controllers.longitudinal.RangeMeasurement` (the range the braking run gives
the paper's controller: to the pedestrian, or to the AEB layer's conflict point) or None before the first.
Returning a plain :class:`~controllers.dbw.DbwCommand` is enough: it is wrapped into a
:class:`~controllers.longitudinal.LongitudinalOutput` whose ``braking`` is True once the command asks for any
brake, and whose internal signals (error, reference speed, force) are NaN. The speed-holding driver keeps
the throttle until the first brake, as with the paper's controller.

The default (no factory) is the paper's nested PD, :class:`~controllers.longitudinal.LongitudinalPD`.
"""
from __future__ import annotations

import importlib
import math
from typing import Callable, Optional

from controllers.dbw import BRAKE_PEDAL_RANGE, CmdType, DbwCommand
from controllers.longitudinal import LongitudinalConfig, LongitudinalOutput, LongitudinalPD


class ControllerSpecError(ValueError):
    """A ``module:factory`` that cannot be loaded or called."""


def load_factory(spec: str) -> Callable:
    """The callable named by ``spec`` (``module:name``); ControllerSpecError says what is wrong."""
    if not isinstance(spec, str) or spec.count(":") != 1 or not all(spec.split(":")):
        raise ControllerSpecError(f"{spec!r} is not of the form module:factory")
    mod_name, attr = spec.split(":")
    try:
        obj = importlib.import_module(mod_name)
    except Exception as err:  # noqa: BLE001 - any failure of the user's module is reported, not raised
        raise ControllerSpecError(f"{spec!r}: module {mod_name!r} cannot be imported "
                                  f"({type(err).__name__}: {err})") from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ControllerSpecError(f"{spec!r}: {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ControllerSpecError(f"{spec!r}: {attr!r} is not callable")
    return obj


def _braking(cmd: DbwCommand) -> bool:
    b = cmd.brake
    return b.cmd_type != CmdType.NONE and b.value > (BRAKE_PEDAL_RANGE[0] if b.cmd_type == CmdType.PEDAL else 0.0)


class _CommandController:
    """Adapts a controller whose ``update`` returns a bare DbwCommand."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self._braking = False

    def update(self, measurement, ego_speed_mps: float, time_s: Optional[float] = None) -> LongitudinalOutput:
        out = self.inner.update(measurement, ego_speed_mps, time_s)
        if isinstance(out, LongitudinalOutput):
            return out
        if not isinstance(out, DbwCommand):
            raise TypeError(f"the controller's update returned {type(out).__name__}; expected DbwCommand or "
                            f"LongitudinalOutput")
        self._braking = self._braking or _braking(out)
        return LongitudinalOutput(out, math.nan, math.nan, math.nan, math.nan, self._braking)


def make_longitudinal(config: LongitudinalConfig, spec: Optional[str] = None):
    """The run's longitudinal controller: the paper's nested PD, or the factory ``spec``'s controller."""
    if spec is None:
        return LongitudinalPD(config)
    ctl = load_factory(spec)(config)
    if not callable(getattr(ctl, "update", None)):
        raise ControllerSpecError(f"{spec!r}: the factory returned {type(ctl).__name__}, which has no update()")
    return _CommandController(ctl)
