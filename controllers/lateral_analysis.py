"""Closed-loop linearisation of the nested lateral controller on the single-track model (pure numpy).

Path-relative states: ``y`` (offset from the path, m, left +), ``psi`` (heading relative to the path,
rad), ``v_y`` and ``r`` of :mod:`controllers.bicycle`, on a straight path (curvature enters only as a
disturbance, cancelled by the feedforward):

    dy/dt = v·psi + v_y,      dpsi/dt = r,      d[v_y, r]/dt = A·[v_y, r] + B·delta_f.

The controller of :mod:`controllers.lateral` without its limits (small angles, no saturation) is a static
gain on the measured ``(y, psi)`` and the gyro's ``r``. Optional extras make the model closer to the car:
a first-order steering lag (``steer_lag_s``) and a measurement delay on ``(y, psi)`` (``delay_s``,
first-order Padé), standing in for the camera's latency.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.bicycle import BicycleParams, sideslip_velocity_for_yaw_rate, state_space, steer_for_yaw_rate
from controllers.lateral import LateralConfig


def controller_gains(config: LateralConfig, speed_mps: float) -> np.ndarray:
    """Linear law ``delta_f = F · [y, psi, r]`` of the controller at ``speed_mps`` (target 0)."""
    v = float(speed_mps)
    p = config.vehicle
    kp, kd = config.gains_at(v)
    s = sideslip_velocity_for_yaw_rate(p, v, 1.0) if config.sideslip_compensation else 0.0
    # r_ref = −kp·y − kd·(v·psi + s·r)
    r_ref = np.array([-kp, -kd * v, -kd * s])
    inv_g = steer_for_yaw_rate(p, v, 1.0) if config.feedforward else 0.0
    return (inv_g + config.k_r) * r_ref - np.array([0.0, 0.0, config.k_r])


def closed_loop_matrix(config: LateralConfig, speed_mps: float, steer_lag_s: float = 0.0,
                       delay_s: float = 0.0) -> tuple[np.ndarray, tuple[str, ...]]:
    """State matrix of the closed loop and the names of its states.

    States: ``y, psi, v_y, r``, then ``delta`` with a steering lag, then two Padé states with a delay.
    """
    if not (math.isfinite(steer_lag_s) and steer_lag_s >= 0.0):
        raise ValueError(f"steer_lag_s={steer_lag_s!r}: must be ≥ 0")
    if not (math.isfinite(delay_s) and delay_s >= 0.0):
        raise ValueError(f"delay_s={delay_s!r}: must be ≥ 0")
    v = float(speed_mps)
    a, b = state_space(config.vehicle, v)
    f = controller_gains(config, v)
    names = ["y", "psi", "v_y", "r"]
    lag = steer_lag_s > 0.0
    pade = delay_s > 0.0
    if lag:
        names.append("delta")
    if pade:
        names += ["y_delay", "psi_delay"]
    n = len(names)
    ix = {k: i for i, k in enumerate(names)}
    m = np.zeros((n, n))
    m[ix["y"], ix["psi"]] = v
    m[ix["y"], ix["v_y"]] = 1.0
    m[ix["psi"], ix["r"]] = 1.0
    m[2:4, 2:4] = a
    # the controller's view of y and psi: direct, or through a first-order Padé e^{-sT} ≈ (1 − sT/2)/(1 + sT/2)
    # realised as z' = −(2/T) z + (4/T) u, u_delayed = z − u
    meas = np.zeros((3, n))
    if pade:
        for k, src in (("y_delay", "y"), ("psi_delay", "psi")):
            m[ix[k], ix[k]] = -2.0 / delay_s
            m[ix[k], ix[src]] = 4.0 / delay_s
        meas[0, ix["y_delay"]], meas[0, ix["y"]] = 1.0, -1.0
        meas[1, ix["psi_delay"]], meas[1, ix["psi"]] = 1.0, -1.0
    else:
        meas[0, ix["y"]] = 1.0
        meas[1, ix["psi"]] = 1.0
    meas[2, ix["r"]] = 1.0
    delta_cmd = f @ meas                     # row: delta_cmd as a function of the states
    if lag:
        m[ix["delta"], :] = delta_cmd / steer_lag_s
        m[ix["delta"], ix["delta"]] -= 1.0 / steer_lag_s
        m[2:4, ix["delta"]] += b
    else:
        m[2:4, :] += np.outer(b, delta_cmd)
    return m, tuple(names)


@dataclass(frozen=True)
class PoleSummary:
    """Closed-loop poles at one speed."""

    speed_mps: float
    poles: np.ndarray
    """Complex eigenvalues, 1/s."""
    stable: bool
    max_real_1ps: float
    """Largest real part, 1/s (< 0 when stable)."""
    min_damping: float
    """Smallest damping ratio −Re/|λ| over the poles (1 for a real stable pole)."""

    def to_dict(self) -> dict:
        """JSON-friendly form."""
        return {"speed_mps": self.speed_mps, "stable": self.stable, "max_real_1ps": self.max_real_1ps,
                "min_damping": self.min_damping,
                "poles": [[float(z.real), float(z.imag)] for z in self.poles]}


def poles_at(config: LateralConfig, speed_mps: float, steer_lag_s: float = 0.0, delay_s: float = 0.0) -> PoleSummary:
    """Eigenvalues of :func:`closed_loop_matrix` with their stability and damping."""
    m, _ = closed_loop_matrix(config, speed_mps, steer_lag_s, delay_s)
    ev = np.linalg.eigvals(m)
    ev = ev[np.lexsort((ev.imag, ev.real))]
    mags = np.abs(ev)
    damping = np.where(mags > 1e-12, -ev.real / np.maximum(mags, 1e-12), 1.0)
    return PoleSummary(float(speed_mps), ev, bool(np.all(ev.real < 0.0)), float(np.max(ev.real)),
                       float(np.min(damping)))


def step_response(config: LateralConfig, speed_mps: float, step_m: float = 3.5, duration_s: float = 10.0,
                  dt_s: float = 0.001, steer_lag_s: float = 0.0, delay_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Offset response ``(t_s, y_m)`` of the linear closed loop to a target step of ``step_m``.

    A target step is the same as starting ``step_m`` right of the path with target 0, so the response
    is computed from that initial condition (exact matrix exponential per step).
    """
    from scipy.linalg import expm

    m, names = closed_loop_matrix(config, speed_mps, steer_lag_s, delay_s)
    x = np.zeros(len(names))
    x[0] = -step_m
    if "y_delay" in names:
        x[names.index("y_delay")] = -2.0 * step_m     # the Padé state settled at the initial offset (z = 2u)
    phi = expm(m * dt_s)
    n = int(round(duration_s / dt_s)) + 1
    ys = np.empty(n)
    for i in range(n):
        ys[i] = x[0] + step_m
        x = phi @ x
    return np.arange(n) * dt_s, ys
