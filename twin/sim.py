"""The twin's runtime: one MKZ in a composed scene, stepped with the tire and DBW models.

Each physics step runs ``mj_step1`` (kinematics, velocities, sensors), the DBW actuators and the
compiled tire kernel on the current state, then ``mj_step2`` (dynamics, integration). Elements are
found by name; per-step work reads and writes MuJoCo's arrays in bulk.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from dm_control import mjcf

from controllers.dbw import DbwCommand
from twin.scene.compose import CAR_PREFIX, SceneSpec, build_scene
from twin.vehicle.actuation import DbwActuation, advance_actuators
from twin.vehicle.spec import STEERING_RATIO, WHEELS, VehicleSpec
from twin.vehicle.tire import N_DIAG, SurfaceParams, corner_kernel, kernel_params, surface

_SENSORS_PER_CORNER = ("hub_pos", "hub_vel", "hub_heading", "spin_rate", "normal_load")


@dataclass(frozen=True)
class TwinConfig:
    """How the twin is built and stepped.

    Parameters
    ----------
    scene : SceneSpec
        Road, pedestrians and the physics time step (s).
    vehicle : VehicleSpec
        Tire, drag, brake and powertrain parameters.
    surface : str or SurfaceParams
        Road surface preset name (dry, wet, snow, ice) or explicit coefficients.
    ideal : bool
        No drag, no rolling resistance, no creep, no brake lag or dead time (analytic cross-checks).
    settle_s : float
        Time the car settles on its springs (brakes held) before each run starts, s.
    """

    scene: SceneSpec = field(default_factory=SceneSpec)
    vehicle: VehicleSpec = field(default_factory=VehicleSpec)
    surface: str | SurfaceParams = "dry"
    ideal: bool = False
    settle_s: float = 1.0


class Twin:
    """A simulated MKZ. Build once, :meth:`reset` per run, then :meth:`command` and :meth:`step`."""

    def __init__(self, config: TwinConfig = TwinConfig()) -> None:
        self.config = config
        self.surface = config.surface if isinstance(config.surface, SurfaceParams) else surface(config.surface)
        self.mjcf_root = build_scene(config.scene)
        self.physics = mjcf.Physics.from_mjcf_model(self.mjcf_root)
        self.model: mujoco.MjModel = self.physics.model.ptr
        self.data: mujoco.MjData = self.physics.data.ptr
        m = self.model
        self.dt = float(m.opt.timestep)
        p = CAR_PREFIX
        self._sensor_adr = np.array(
            [[m.sensor(f"{p}{s}_{w}").adr[0] for s in _SENSORS_PER_CORNER] for w in WHEELS], dtype=np.int64)
        self._chassis = m.body(f"{p}chassis").id
        self._wheel_bodies = np.array([m.body(f"{p}wheel_{w}").id for w in WHEELS], dtype=np.int64)
        self._spin_dofs = np.array([m.joint(f"{p}spin_{w}").dofadr[0] for w in WHEELS], dtype=np.int64)
        self._spin_qpos = np.array([m.joint(f"{p}spin_{w}").qposadr[0] for w in WHEELS], dtype=np.int64)
        self._spin_inertia = np.array(
            [m.body_inertia[b][1] + m.dof_armature[d] for b, d in zip(self._wheel_bodies, self._spin_dofs)])
        root_body = m.body_rootid[self._chassis]          # the attachment frame carrying the free joint
        self._root_dof = int(m.jnt_dofadr[m.body_jntadr[root_body]])
        self._root_qpos = int(m.jnt_qposadr[m.body_jntadr[root_body]])
        self._com_adr = int(m.sensor(f"{p}com_vel").adr[0])
        self._mount_site = m.site(f"{p}sensor_mount").id
        self._bumper_site = m.site(f"{p}front_bumper").id
        self._rear_bumper_site = m.site(f"{p}rear_bumper").id
        self._steer_act = np.array([m.actuator(f"{p}steer_{w}").id for w in ("fl", "fr")], dtype=np.int64)
        veh = config.vehicle
        self.wheel_radius_m = veh.tire.radius_m
        self._params = kernel_params(self.surface, veh.tire, veh.aero.drag_coeff_n_s2_m2, self.dt, config.ideal)
        self.actuation = DbwActuation(veh.brake, veh.powertrain, veh.tire.radius_m, self.dt, ideal=config.ideal)
        self.diag = np.zeros((4, N_DIAG))
        self._sd = self.data.sensordata
        self._xfrc = self.data.xfrc_applied
        self._qfrc = self.data.qfrc_applied
        self._settled_qpos = self._settle(config.settle_s)
        self.time_s = 0.0

    # ----------------------------------------------------------------------------- set-up
    def _settle(self, seconds: float) -> np.ndarray:
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        self.actuation.reset(brake_torque_nm=1000.0)
        for _ in range(int(round(seconds / self.dt))):
            self._step()
        return d.qpos.copy()

    def reset(self, speed_mps: float = 0.0, x_m: float = 0.0) -> None:
        """Put the settled car at world x = ``x_m`` (chassis origin), rolling at ``speed_mps`` (m/s)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self._settled_qpos
        d.qpos[self._root_qpos] += x_m - self._settled_qpos[self._root_qpos]
        d.qvel[:] = 0.0
        d.qvel[self._root_dof] = speed_mps
        d.qvel[self._spin_dofs] = speed_mps / self.wheel_radius_m
        self._xfrc[:] = 0.0
        self._qfrc[:] = 0.0
        self.actuation.reset()
        mujoco.mj_forward(m, d)
        self.time_s = 0.0

    def place_mocap(self, body_name: str, x_m: float, y_m: float, z_m: float = 0.0) -> None:
        """Move a mocap body (a pedestrian's attachment frame, e.g. ``"pedestrian_0/"``) to world (x, y, z)."""
        mocap_id = self.model.body(body_name).mocapid[0]
        if mocap_id < 0:
            raise ValueError(f"body {body_name!r} is not a mocap body")
        self.data.mocap_pos[mocap_id] = (x_m, y_m, z_m)

    # ----------------------------------------------------------------------------- stepping
    def command(self, cmd: DbwCommand) -> None:
        """Latch a DBW command (brake, throttle, steering) until the next one."""
        self.actuation.command(cmd)
        road_wheel = cmd.steering_wheel_angle_rad / STEERING_RATIO
        self.data.ctrl[self._steer_act] = road_wheel

    def _step(self) -> None:
        m, d = self.model, self.data
        mujoco.mj_step1(m, d)
        act = self.actuation
        advance_actuators(act.state, act.ring, act.params, self._sd[self._com_adr], act.brake_nm, act.drive_nm)
        corner_kernel(self._sd, self._sensor_adr, self._spin_inertia, act.drive_nm, act.brake_nm, self._params,
                      self._wheel_bodies, self._spin_dofs, self._chassis, self._com_adr, self._xfrc, self._qfrc,
                      self.diag)
        mujoco.mj_step2(m, d)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps."""
        step = self._step
        for _ in range(n):
            step()
        self.time_s += n * self.dt

    # ----------------------------------------------------------------------------- state
    @property
    def speed_mps(self) -> float:
        """Forward speed of the car's centre of mass along the chassis x axis, m/s."""
        v = self._sd[self._com_adr:self._com_adr + 3]
        xm = self.data.xmat[self._chassis]
        return float(v[0] * xm[0] + v[1] * xm[3] + v[2] * xm[6])

    @property
    def yaw_rad(self) -> float:
        """Heading of the chassis x axis in the ground plane, rad."""
        xm = self.data.xmat[self._chassis]
        return math.atan2(xm[3], xm[0])

    @property
    def pitch_rad(self) -> float:
        """Nose-down positive pitch of the chassis, rad."""
        xm = self.data.xmat[self._chassis]
        return math.asin(max(-1.0, min(1.0, -xm[6])))

    def chassis_pos(self) -> np.ndarray:
        """World position of the chassis frame (mid-wheelbase, wheel-centre height), m."""
        return self.data.xpos[self._chassis].copy()

    def mount_pos(self) -> np.ndarray:
        """World position of the roof-rack sensor mount, m."""
        return self.data.site_xpos[self._mount_site].copy()

    def front_bumper_pos(self) -> np.ndarray:
        """World position of the front bumper's centre, m."""
        return self.data.site_xpos[self._bumper_site].copy()

    def rear_bumper_pos(self) -> np.ndarray:
        """World position of the rear bumper's centre, m."""
        return self.data.site_xpos[self._rear_bumper_site].copy()

    def wheel_speeds_rad_s(self) -> np.ndarray:
        """Spin rates of the four wheels (FL, FR, RL, RR), rad/s."""
        return self.data.qvel[self._spin_dofs].copy()

    @property
    def total_mass_kg(self) -> float:
        """Mass of the whole car, kg (from the compiled model)."""
        return float(self.model.body_subtreemass[self._chassis])

    @property
    def effective_mass_kg(self) -> float:
        """Translational inertia including the wheels' spin inertia, m + ΣI/R², kg."""
        return self.total_mass_kg + float(np.sum(self._spin_inertia)) / self.wheel_radius_m ** 2
