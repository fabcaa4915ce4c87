"""The Dataspeed DBW actuation model: brake and throttle commands → wheel torques.

Brake: the command (PEDAL, PERCENT or TORQUE) is turned into a torque request through Dataspeed's
pedal table (:mod:`controllers.dbw`), delayed by a dead time, then followed with a first-order lag,
capped at 3412 N·m and split front/rear. Throttle: pedal → drive-demand fraction through the throttle
table, a first-order lag, then the powertrain's wheel-torque map on the front (driven) axle.
In ``ideal`` mode the brake torque is exactly the commanded one (no table quantisation beyond the
command, no dead time, no lag).

The actuators advance every physics step inside the twin's compiled step (exact discretisation of
the lags for an input held over the step; the dead time is a ring buffer of whole steps).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from controllers.dbw import (
    BRAKE_TORQUE_MAX_NM,
    DbwCommand,
    brake_torque_request_nm,
    throttle_fraction_request,
)
from twin.validation import check_ranges


@dataclass(frozen=True)
class BrakeParams:
    """Brake system parameters.

    Parameters
    ----------
    dead_time_s : float
        Pure delay from command to the start of the torque response, s. Assumed 0.10 (no authoritative
        figure; 0.1–0.3 s is typical, ``pedestrian_aeb_protocols.md``). 0 allowed.
    lag_s : float
        First-order time constant of the hydraulic torque build-up, s. Assumed 0.05 (with the dead time,
        95 % of a step in 0.25 s, inside the reference's 0.1–0.3 s). 0 allowed
        (torque follows the delayed request immediately).
    front_share : float
        Fraction of the brake torque on the front axle. Assumed 0.70 (typical front bias).
    max_torque_nm : float
        Whole-car brake torque limit, N·m (Dataspeed TORQUE_MAX 3412).
    """

    dead_time_s: float = 0.10
    lag_s: float = 0.05
    front_share: float = 0.70
    max_torque_nm: float = BRAKE_TORQUE_MAX_NM

    def __post_init__(self) -> None:
        check_ranges("brake", self, {"dead_time_s": (0.0, 2.0), "lag_s": (0.0, 5.0), "front_share": (0.0, 1.0),
                                     "max_torque_nm": (0.0, BRAKE_TORQUE_MAX_NM)})


@dataclass(frozen=True)
class PowertrainParams:
    """Front-wheel-drive hybrid powertrain: drive torque at the wheels for a demand fraction.

    ``T(v, f) = f · min(T_max, P_max / ω_wheel)`` summed over the front axle, plus a creep torque in
    Drive that fades out linearly up to ``creep_fade_speed_mps``.

    Parameters
    ----------
    max_wheel_torque_nm : float
        Peak drive torque summed over both front wheels, N·m. Assumed 2500 (≈ 4.4 m/s² launch).
    max_power_w : float
        Peak power at the wheels, W. Assumed 120 kW (the MKZ Hybrid's 188 hp system power less losses).
    lag_s : float
        First-order time constant of the drive-torque response, s. Assumed 0.20.
    creep_torque_nm : float
        Drive torque in Drive with no pedal at standstill, N·m, both wheels. Assumed 150.
    creep_fade_speed_mps : float
        Speed at which the creep torque has faded to zero, m/s. Assumed 2.0.
    """

    max_wheel_torque_nm: float = 2500.0
    max_power_w: float = 120_000.0
    lag_s: float = 0.20
    creep_torque_nm: float = 150.0
    creep_fade_speed_mps: float = 2.0


# layout of the actuator state and parameter vectors used by the compiled step
S_BRAKE_REQ, S_BRAKE, S_THROTTLE_REQ, S_THROTTLE, S_RING_POS = range(5)
N_STATE = 5
(A_BRAKE_ALPHA, A_THROTTLE_ALPHA, A_FRONT_SHARE, A_MAX_TORQUE, A_MAX_POWER, A_CREEP, A_CREEP_FADE,
 A_RADIUS) = range(8)
N_ACT_PARAMS = 8


@numba.njit(cache=True)
def advance_actuators(state, ring, ap, speed_mps, brake_nm, drive_nm):
    """One physics step of the actuators: dead time, lags, brake split, drive-torque map (in place)."""
    req = state[S_BRAKE_REQ]
    n = ring.shape[0]
    if n > 0:
        pos = int(state[S_RING_POS])
        delayed = ring[pos]
        ring[pos] = req
        state[S_RING_POS] = (pos + 1) % n
    else:
        delayed = req
    state[S_BRAKE] += ap[A_BRAKE_ALPHA] * (delayed - state[S_BRAKE])
    state[S_THROTTLE] += ap[A_THROTTLE_ALPHA] * (state[S_THROTTLE_REQ] - state[S_THROTTLE])
    torque = state[S_BRAKE]
    front = 0.5 * ap[A_FRONT_SHARE] * torque
    rear = 0.5 * torque - front
    brake_nm[0] = front
    brake_nm[1] = front
    brake_nm[2] = rear
    brake_nm[3] = rear
    v = abs(speed_mps)
    omega = v / ap[A_RADIUS]
    cap = ap[A_MAX_TORQUE]
    if omega * cap > ap[A_MAX_POWER]:
        cap = ap[A_MAX_POWER] / omega
    drive = state[S_THROTTLE] * cap
    if ap[A_CREEP_FADE] > 0.0 and v < ap[A_CREEP_FADE]:
        drive += ap[A_CREEP] * (1.0 - v / ap[A_CREEP_FADE])
    drive_nm[0] = 0.5 * drive
    drive_nm[1] = 0.5 * drive
    drive_nm[2] = 0.0
    drive_nm[3] = 0.0


class DbwActuation:
    """Turns :class:`~controllers.dbw.DbwCommand` into per-wheel brake and drive torques.

    Call :meth:`command` at each control tick; the twin's compiled step calls
    :func:`advance_actuators` on :attr:`state` every physics step, which fills ``brake_nm`` and
    ``drive_nm`` (order FL, FR, RL, RR; N·m) in place.
    """

    def __init__(self, brake: BrakeParams, powertrain: PowertrainParams, wheel_radius_m: float,
                 dt_s: float, ideal: bool = False) -> None:
        self.brake_params = brake
        self.pt = powertrain
        self.ideal = ideal
        lag = 0.0 if ideal else brake.lag_s
        ap = np.zeros(N_ACT_PARAMS)
        ap[A_BRAKE_ALPHA] = 1.0 if lag == 0.0 else 1.0 - math.exp(-dt_s / lag)
        ap[A_THROTTLE_ALPHA] = 1.0 if powertrain.lag_s == 0.0 else 1.0 - math.exp(-dt_s / powertrain.lag_s)
        ap[A_FRONT_SHARE] = brake.front_share
        ap[A_MAX_TORQUE] = powertrain.max_wheel_torque_nm
        ap[A_MAX_POWER] = powertrain.max_power_w
        ap[A_CREEP] = 0.0 if ideal else powertrain.creep_torque_nm
        ap[A_CREEP_FADE] = 0.0 if ideal else powertrain.creep_fade_speed_mps
        ap[A_RADIUS] = wheel_radius_m
        self.params = ap
        self.state = np.zeros(N_STATE)
        self.ring = np.zeros(0 if ideal else int(round(brake.dead_time_s / dt_s)))
        self.brake_nm = np.zeros(4)
        self.drive_nm = np.zeros(4)
        self.reset()

    def reset(self, brake_torque_nm: float = 0.0, throttle_fraction: float = 0.0) -> None:
        """Hold a given brake torque (N·m) and throttle fraction, with no other command pending."""
        self.state[:] = (brake_torque_nm, brake_torque_nm, throttle_fraction, throttle_fraction, 0.0)
        self.ring[:] = brake_torque_nm

    def command(self, cmd: DbwCommand) -> None:
        """Latch a new command (held until the next one)."""
        self.state[S_BRAKE_REQ] = min(brake_torque_request_nm(cmd.brake), self.brake_params.max_torque_nm)
        self.state[S_THROTTLE_REQ] = throttle_fraction_request(cmd.throttle)

    @property
    def brake_request_nm(self) -> float:
        """Brake torque requested by the latest command, N·m (whole car)."""
        return float(self.state[S_BRAKE_REQ])

    @property
    def brake_torque_nm(self) -> float:
        """Actual brake torque after dead time and lag, N·m (whole car)."""
        return float(self.state[S_BRAKE])

    @property
    def throttle_fraction(self) -> float:
        """Actual drive-demand fraction after the lag, 0–1."""
        return float(self.state[S_THROTTLE])
