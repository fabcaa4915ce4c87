"""Linear single-track ("bicycle") model of the car's lateral dynamics (pure numpy).

The model of the paper (after Antonov et al.): states ``[v_y, r]`` — lateral velocity of the centre
of mass in the body frame (m/s, positive left) and yaw rate (rad/s, positive left) — driven by the
front road-wheel angle ``delta_f`` (rad, positive left), at a constant forward speed ``v_x``:

    d v_y / dt = −(c_f + c_r)/(m v_x) · v_y + ((c_r l_r − c_f l_f)/(m v_x) − v_x) · r + c_f/m · delta_f
    d r   / dt = (c_r l_r − c_f l_f)/(I_z v_x) · v_y − (c_f l_f² + c_r l_r²)/(I_z v_x) · r + c_f l_f/I_z · delta_f

``c_f``, ``c_r`` are axle cornering stiffnesses (both tires, N/rad), ``l_f``, ``l_r`` the axle distances
from the centre of mass (m), ``I_z`` the yaw inertia (kg·m²).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_SPEED_MPS = 1.0
"""Lowest forward speed the model is evaluated at, m/s (the equations divide by v_x)."""


@dataclass(frozen=True)
class BicycleParams:
    """Parameters of the linear single-track model.

    Parameters
    ----------
    mass_kg : float
        Whole-car mass, kg.
    yaw_inertia_kg_m2 : float
        Yaw inertia about the centre of mass, kg·m².
    lf_m, lr_m : float
        Distance from the centre of mass forward to the front axle and back to the rear axle, m.
    cf_n_per_rad, cr_n_per_rad : float
        Front and rear axle cornering stiffness (two tires each), N/rad.
    steering_ratio : float
        Steering-wheel angle per road-wheel angle.
    """

    mass_kg: float
    yaw_inertia_kg_m2: float
    lf_m: float
    lr_m: float
    cf_n_per_rad: float
    cr_n_per_rad: float
    steering_ratio: float = 14.8

    def __post_init__(self) -> None:
        for name in ("mass_kg", "yaw_inertia_kg_m2", "lf_m", "lr_m", "cf_n_per_rad", "cr_n_per_rad",
                     "steering_ratio"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"bicycle {name}={v!r}: must be a finite number > 0")

    @property
    def wheelbase_m(self) -> float:
        """Axle-to-axle distance l_f + l_r, m."""
        return self.lf_m + self.lr_m

    @property
    def understeer_gradient_rad_s2_per_m(self) -> float:
        """Understeer gradient K = m/L · (l_r/c_f − l_f/c_r), rad per m/s² of lateral acceleration."""
        return self.mass_kg / self.wheelbase_m * (self.lr_m / self.cf_n_per_rad - self.lf_m / self.cr_n_per_rad)

    @property
    def characteristic_speed_mps(self) -> float:
        """Speed at which the yaw-rate gain is half the kinematic one, sqrt(L/K), m/s (inf if K ≤ 0)."""
        k = self.understeer_gradient_rad_s2_per_m
        return math.sqrt(self.wheelbase_m / k) if k > 0 else math.inf


def _speed(speed_mps: float) -> float:
    v = float(speed_mps)
    if not (math.isfinite(v) and v >= MIN_SPEED_MPS):
        raise ValueError(f"speed_mps={speed_mps!r}: the linear model needs a speed ≥ {MIN_SPEED_MPS} m/s")
    return v


def state_space(p: BicycleParams, speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the model at ``speed_mps``: d/dt [v_y, r] = A·[v_y, r] + B·delta_f."""
    v = _speed(speed_mps)
    m, iz, lf, lr, cf, cr = p.mass_kg, p.yaw_inertia_kg_m2, p.lf_m, p.lr_m, p.cf_n_per_rad, p.cr_n_per_rad
    a = np.array([[-(cf + cr) / (m * v), (cr * lr - cf * lf) / (m * v) - v],
                  [(cr * lr - cf * lf) / (iz * v), -(cf * lf ** 2 + cr * lr ** 2) / (iz * v)]])
    b = np.array([cf / m, cf * lf / iz])
    return a, b


def yaw_rate_gain(p: BicycleParams, speed_mps: float) -> float:
    """Steady-state yaw rate per road-wheel angle, v / (L + K v²), (rad/s)/rad."""
    v = _speed(speed_mps)
    return v / (p.wheelbase_m + p.understeer_gradient_rad_s2_per_m * v * v)


def steady_state(p: BicycleParams, speed_mps: float, delta_f_rad: float) -> tuple[float, float]:
    """Steady ``(v_y_mps, r_rad_s)`` for a constant road-wheel angle (solves A·x + B·delta = 0)."""
    a, b = state_space(p, speed_mps)
    x = np.linalg.solve(a, -b * float(delta_f_rad))
    return float(x[0]), float(x[1])


def steer_for_yaw_rate(p: BicycleParams, speed_mps: float, yaw_rate_rad_s: float) -> float:
    """Road-wheel angle holding ``yaw_rate_rad_s`` in the steady state, rad (inverse of the gain)."""
    return float(yaw_rate_rad_s) / yaw_rate_gain(p, max(float(speed_mps), MIN_SPEED_MPS))


def sideslip_velocity_for_yaw_rate(p: BicycleParams, speed_mps: float, yaw_rate_rad_s: float) -> float:
    """Steady-state lateral velocity of the centre of mass at a yaw rate, m/s.

    From the rear axle's force balance: v_y = r · (l_r − m l_f v² / (c_r L)).
    """
    v = max(float(speed_mps), 0.0)
    return float(yaw_rate_rad_s) * (p.lr_m - p.mass_kg * p.lf_m * v * v / (p.cr_n_per_rad * p.wheelbase_m))
