"""A named, typed view of the twin's state vector, so callers never index it by constants.

:meth:`twin.sim.Twin.state` fills the compiled state vector (:func:`twin.vehicle.step.read_state`) and
returns this view of it. The vector is reused by the next read: :meth:`VehicleState.copy` keeps a value.
"""
from __future__ import annotations

import numpy as np

from twin.vehicle.step import (ST_BUMPER_X, ST_CHASSIS_X, ST_CHASSIS_Y, ST_MOUNT_X, ST_MOUNT_Y, ST_PITCH, ST_SPEED,
                               ST_WHEEL_FL, ST_WHEEL_RR, ST_YAW)


class VehicleState:
    """The car's pose, speed, sensor-mount and bumper positions and wheel spin rates (world frame, SI).

    Parameters
    ----------
    vector : numpy.ndarray
        The state vector of :func:`twin.vehicle.step.read_state` (not copied).
    """

    __slots__ = ("_v",)

    def __init__(self, vector: np.ndarray) -> None:
        self._v = vector

    @property
    def chassis_x_m(self) -> float:
        """World x of the chassis origin (rear axle centre), m."""
        return self._v.item(ST_CHASSIS_X)

    @property
    def chassis_y_m(self) -> float:
        """World y of the chassis origin, m."""
        return self._v.item(ST_CHASSIS_Y)

    @property
    def yaw_rad(self) -> float:
        """Heading of the chassis x axis, rad (counter-clockwise from world x)."""
        return self._v.item(ST_YAW)

    @property
    def pitch_rad(self) -> float:
        """Pitch of the chassis, rad (positive nose down)."""
        return self._v.item(ST_PITCH)

    @property
    def speed_mps(self) -> float:
        """Forward speed of the centre of mass along the chassis x axis, m/s."""
        return self._v.item(ST_SPEED)

    @property
    def mount_x_m(self) -> float:
        """World x of the roof-rack sensor mount, m."""
        return self._v.item(ST_MOUNT_X)

    @property
    def mount_y_m(self) -> float:
        """World y of the roof-rack sensor mount, m."""
        return self._v.item(ST_MOUNT_Y)

    @property
    def bumper_x_m(self) -> float:
        """World x of the front bumper's centre, m."""
        return self._v.item(ST_BUMPER_X)

    @property
    def wheel_speeds_rad_s(self) -> tuple[float, float, float, float]:
        """Spin rates of the wheels FL, FR, RL, RR, rad/s."""
        return tuple(self._v[ST_WHEEL_FL:ST_WHEEL_RR + 1].tolist())

    def copy(self) -> "VehicleState":
        """A view of a copy of the vector (survives the next read)."""
        return VehicleState(self._v.copy())
