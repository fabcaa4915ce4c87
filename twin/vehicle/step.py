"""The compiled per-step vehicle update and state read-out (one call each, to keep Python out of the
physics step)."""
from __future__ import annotations

import math

import numba

from twin.vehicle.actuation import advance_actuators
from twin.vehicle.tire import corner_kernel

# fields of the state vector filled by :func:`read_state`
(ST_CHASSIS_X, ST_CHASSIS_Y, ST_YAW, ST_PITCH, ST_SPEED, ST_MOUNT_X, ST_MOUNT_Y, ST_BUMPER_X,
 ST_WHEEL_FL, ST_WHEEL_FR, ST_WHEEL_RL, ST_WHEEL_RR) = range(12)
N_STATE_FIELDS = 12
# layout of the index vector read_state takes
IX_CHASSIS, IX_MOUNT, IX_BUMPER, IX_COM_ADR, IX_SPIN0 = 0, 1, 2, 3, 4


@numba.njit(cache=True)
def vehicle_step(sensordata, sensor_adr, spin_inertia, p, wheel_bodies, spin_dofs, chassis, com_adr,
                 act_state, ring, ap, brake_nm, drive_nm, xfrc, qfrc, diag):
    """Actuators then tire forces for one physics step (between ``mj_step1`` and ``mj_step2``)."""
    advance_actuators(act_state, ring, ap, sensordata[com_adr], brake_nm, drive_nm)
    corner_kernel(sensordata, sensor_adr, spin_inertia, drive_nm, brake_nm, p, wheel_bodies, spin_dofs,
                  chassis, com_adr, xfrc, qfrc, diag)


@numba.njit(cache=True)
def read_state(xpos, xmat, site_xpos, qvel, sensordata, ix, out):
    """Fill ``out`` with the car's pose, speed, key site positions and wheel spin rates."""
    c = ix[IX_CHASSIS]
    out[ST_CHASSIS_X] = xpos[c, 0]
    out[ST_CHASSIS_Y] = xpos[c, 1]
    r00, r10, r20 = xmat[c, 0], xmat[c, 3], xmat[c, 6]
    out[ST_YAW] = math.atan2(r10, r00)
    out[ST_PITCH] = math.asin(max(-1.0, min(1.0, -r20)))
    a = ix[IX_COM_ADR]
    out[ST_SPEED] = sensordata[a] * r00 + sensordata[a + 1] * r10 + sensordata[a + 2] * r20
    out[ST_MOUNT_X] = site_xpos[ix[IX_MOUNT], 0]
    out[ST_MOUNT_Y] = site_xpos[ix[IX_MOUNT], 1]
    out[ST_BUMPER_X] = site_xpos[ix[IX_BUMPER], 0]
    for i in range(4):
        out[ST_WHEEL_FL + i] = qvel[ix[IX_SPIN0 + i]]
