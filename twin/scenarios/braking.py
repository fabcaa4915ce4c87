"""One pedestrian braking run: the paper's test, headless.

The car rolls at the test speed towards a standing pedestrian; the driver holds the speed until the
nested PD controller brakes; the run ends 1 s after the car stops, at the first contact with the
pedestrian (Euro NCAP's end condition), or at ``max_time_s``.

Distances (all along the road, +x):
``gap_m`` — sensor mount to the pedestrian's centre (the paper's measure and the controller's input);
``bumper_gap_m`` — front bumper to the pedestrian's near face (negative once they overlap).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from controllers.dbw import CmdType, DbwCommand
from controllers.longitudinal import LongitudinalConfig, LongitudinalPD
from controllers.driver import SpeedHoldDriver
from twin.scene.compose import PedestrianPlacement, SceneSpec
from twin.scene.pedestrian import Motion
from twin.scene.road import RoadSpec
from twin.sensors.range import NoisyRange, NoisyRangeParams, TruthRange
from twin.sim import Twin, TwinConfig
from twin.validation import check_rate_multiples
from twin.vehicle.actuation import S_BRAKE, S_BRAKE_REQ, S_THROTTLE
from twin.vehicle.spec import LENGTH_M, WIDTH_M
from twin.vehicle.step import (ST_BUMPER_X, ST_CHASSIS_X, ST_CHASSIS_Y, ST_MOUNT_X, ST_MOUNT_Y, ST_PITCH, ST_SPEED,
                               ST_WHEEL_FL, ST_WHEEL_FR, ST_WHEEL_RL, ST_WHEEL_RR, ST_YAW)

TRACE_COLUMNS = (
    "time_s", "position_m", "speed_mps", "accel_mps2", "gap_m", "measured_gap_m", "measurement_stamp_s",
    "bumper_gap_m",
    "reference_speed_mps", "force_n", "brake_pedal", "brake_torque_cmd_nm", "brake_torque_nm",
    "throttle_pedal", "throttle_fraction", "pitch_rad",
    "wheel_speed_fl_rad_s", "wheel_speed_fr_rad_s", "wheel_speed_rl_rad_s", "wheel_speed_rr_rad_s",
    "lane_offset_m", "steering_wheel_angle_rad",
)
"""Columns of ``trace.csv`` (units in the names)."""

CURVE_LEAD_IN_M = 60.0
"""Straight road before the curve of a curved braking run, m (the car starts 50 m in, at x = 0)."""
LATERAL_HOLD_SPEED_MPS = 1.0
"""Below this speed the lane keeper holds its last steering angle (a stopping car cannot steer itself back), m/s."""

STOPPED_SPEED_MPS = 0.02
"""Speed below which the car counts as stopped, m/s."""


class BrakeScenario(BaseModel):
    """Configuration of one braking run (unknown keys are errors)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    speed_mps: float = Field(8.13, gt=0.0, le=40.0, description="test speed, m/s")
    pedestrian_distance_m: float = Field(30.0, gt=0.0, le=200.0,
                                         description="sensor mount to pedestrian at start, m")
    stop_distance_m: float = Field(5.0, ge=0.0, le=50.0, description="safety distance kept, m")
    perception: Literal["truth", "noisy", "camera"] = "truth"
    seed: int = Field(0, ge=0, le=2**32 - 1)
    kp: float = Field(0.8, gt=0.0, le=10.0, description="outer proportional gain, 1/s")
    kd: float = Field(0.1, ge=0.0, le=10.0, description="outer derivative gain")
    k: float = Field(10_000.0, gt=0.0, le=1e6, description="inner gain, N·s/m")
    pedestrian_in_path: bool = False
    ideal: bool = False
    surface: Literal["dry", "wet", "snow", "ice"] = "dry"
    derivative: Literal["ego_speed", "distance_rate"] = "ego_speed"
    max_time_s: float = Field(60.0, gt=0.0, le=600.0)
    camera_hz: float = Field(15.0, ge=1.0, le=60.0, description="camera frame rate (perception camera), Hz")
    latency: Literal["fixed", "measured"] = "fixed"
    fixed_latency_s: float = Field(0.10, ge=0.0, le=1.0, description="capture + inference latency (fixed), s")
    tracker: bool = True
    timestep_s: float = Field(0.002, gt=0.0, le=0.01, description="physics step, s")
    control_period_s: float = Field(0.02, gt=0.0, le=0.2, description="controller period, s (DBW 50 Hz)")
    trace_period_s: float = Field(0.01, gt=0.0, le=0.01, description="trace sample period, s (≥ 100 Hz)")
    lateral: Literal["none", "keep"] = "none"
    road: Literal["straight", "curved"] = "straight"
    radius_m: float = Field(150.0, description="curve radius (road curved), m; |R| ≥ 20, > 0 turns left")

    @model_validator(mode="after")
    def _cross_checks(self) -> "BrakeScenario":
        if self.road == "curved" and self.lateral != "keep":
            raise ValueError("road='curved' needs lateral='keep' (--lateral keep): nothing else steers the car")
        if self.road == "curved" and not abs(self.radius_m) >= 20.0:
            raise ValueError(f"radius_m={self.radius_m}: allowed |radius| ≥ 20 m (sign: left > 0, right < 0)")
        if self.lateral == "keep" and self.perception == "camera":
            raise ValueError("lateral='keep' works with perception 'truth' or 'noisy' (the camera's pedestrian "
                             "gate assumes a straight road); camera lane keeping is `twin lane --perception camera`")
        if self.stop_distance_m >= self.pedestrian_distance_m:
            raise ValueError(f"stop_distance_m={self.stop_distance_m} must be less than "
                             f"pedestrian_distance_m={self.pedestrian_distance_m}")
        check_rate_multiples(self.timestep_s, self.control_period_s, self.trace_period_s)
        return self


def scene_for(cfg: BrakeScenario) -> TwinConfig:
    """The twin configuration a braking run needs (one pedestrian, a road long enough)."""
    length = max(150.0, cfg.pedestrian_distance_m + 100.0)
    if cfg.road == "curved":
        road = RoadSpec(kind="curved", radius_m=cfg.radius_m, length_m=length, lead_in_m=CURVE_LEAD_IN_M,
                        start_x_m=-50.0)
    else:
        road = RoadSpec(length_m=length, start_x_m=-50.0)
    if cfg.perception == "camera":
        from twin.scenarios.camera_loop import camera_pedestrian
        ped = camera_pedestrian(cfg.pedestrian_distance_m, 0.0, cfg.seed)
    else:
        ped = PedestrianPlacement(cfg.pedestrian_distance_m, 0.0)
    scene = SceneSpec(road=road, pedestrians=(ped,), timestep_s=cfg.timestep_s)
    return TwinConfig(scene=scene, surface=cfg.surface, ideal=cfg.ideal)


@dataclass
class BrakeRun:
    """Result of :func:`run_brake`: the trace (one row per sample) and the run's events."""

    config: BrakeScenario
    trace: np.ndarray
    pedestrian_xy_m: tuple[float, float]
    brake_onset_time_s: Optional[float]
    stop_time_s: Optional[float]
    collision: bool
    impact_speed_mps: float
    contact_time_s: Optional[float]
    end_reason: str
    wall_time_s: float
    mass_kg: float
    effective_mass_kg: float
    camera: Optional[object] = None
    """The run's :class:`~twin.scenarios.camera_loop.CameraLoop` (``perception="camera"`` only)."""
    stage_wall_s: Optional[dict] = None
    """Wall-clock seconds spent stepping physics, in the range source (render + perception) and in control."""

    def column(self, name: str) -> np.ndarray:
        """One trace column by name."""
        return self.trace[:, TRACE_COLUMNS.index(name)]


def footprints_overlap(car_xy, car_yaw: float, ped_xy, ped_depth: float, ped_width: float,
                       ped_yaw: float = 0.0) -> bool:
    """Whether the car's footprint rectangle overlaps the pedestrian's rectangle (depth along ``ped_yaw``)."""
    c, s = math.cos(car_yaw), math.sin(car_yaw)
    car_axes = ((c, s), (-s, c))
    car_half = (0.5 * LENGTH_M, 0.5 * WIDTH_M)
    cp, sp = math.cos(ped_yaw), math.sin(ped_yaw)
    ped_axes = ((cp, sp), (-sp, cp))
    ped_half = (0.5 * ped_depth, 0.5 * ped_width)
    d = (ped_xy[0] - car_xy[0], ped_xy[1] - car_xy[1])
    for ax in car_axes + ped_axes:
        dist = abs(d[0] * ax[0] + d[1] * ax[1])
        r_car = sum(h * abs(a[0] * ax[0] + a[1] * ax[1]) for h, a in zip(car_half, car_axes))
        r_ped = sum(h * abs(a[0] * ax[0] + a[1] * ax[1]) for h, a in zip(ped_half, ped_axes))
        if dist > r_car + r_ped:
            return False
    return True


def run_brake(cfg: BrakeScenario, twin: Optional[Twin] = None, models=None, video_path=None,
              ground_truth: bool = True, on_command: Optional[Callable[[float, DbwCommand], None]] = None
              ) -> BrakeRun:
    """Run one braking test; ``twin`` may be reused across runs with the same :func:`scene_for`.

    With ``perception="camera"``: ``models`` = (detector, box3d) already loaded (default: the shipped
    ones), ``video_path`` for an annotated MP4, ``ground_truth`` to score detections each frame.
    ``on_command(time_s, command)`` is called with every command the twin applies, at the control rate
    (the HIL mirror puts them on the bus); an exception it raises ends the run.
    """
    twin = twin or Twin(scene_for(cfg))
    wall0 = time.perf_counter()
    if abs(twin.dt - cfg.timestep_s) > 1e-12:
        raise ValueError(f"twin timestep {twin.dt} differs from timestep_s={cfg.timestep_s}")
    twin.reset(speed_mps=cfg.speed_mps)
    mount0 = twin.mount_pos()
    road = twin.config.scene.road
    curved = road.kind == "curved"
    road_yaw = 0.0
    if curved:
        # distances run along the road: the pedestrian stands the given arc length ahead of the mount
        s_mount0, lat_mount0 = road.to_road(float(mount0[0]), float(mount0[1]))
        s_ped = s_mount0 + cfg.pedestrian_distance_m
        px, py, road_yaw = road.point(s_ped, 0.0 if cfg.pedestrian_in_path else lat_mount0)
        ped_x, ped_y, road_yaw = float(px), float(py), float(road_yaw)
    else:
        ped_x = float(mount0[0] + cfg.pedestrian_distance_m)
        ped_y = 0.0 if cfg.pedestrian_in_path else float(mount0[1])
    heading = road_yaw + (math.pi if cfg.perception == "camera" else 0.0)
    twin.pedestrians.set_motion(0, Motion(start=(ped_x, ped_y), heading_rad=heading))
    twin.pedestrians.update(0.0)
    _, ped_width, ped_depth = twin.pedestrians.target_dims(0)

    ctl = LongitudinalPD(LongitudinalConfig(kp=cfg.kp, kd=cfg.kd, k=cfg.k, stop_distance_m=cfg.stop_distance_m,
                                            wheel_radius_m=twin.wheel_radius_m, derivative=cfg.derivative,
                                            output="torque" if cfg.ideal else "pedal"))
    lateral = None
    if cfg.lateral == "keep":
        from controllers.lateral import LateralConfig, LateralController, LateralMeasurement
        lateral = LateralController(LateralConfig(vehicle=twin.bicycle_params(), control_period_s=cfg.control_period_s))
    steer = 0.0
    lane_off = math.nan
    s_hint = road.to_road(float(mount0[0]), float(mount0[1]))[0] if curved else 0.0
    loop = None
    if cfg.perception == "camera":
        from twin.scenarios.camera_loop import CameraLoop
        from twin.sensors.camera_range import CameraRangeParams
        loop = CameraLoop(twin, ped_x, cfg.seed, CameraRangeParams(rate_hz=cfg.camera_hz, latency=cfg.latency,
                                                                   fixed_latency_s=cfg.fixed_latency_s),
                          tracker=cfg.tracker, models=models, video_path=video_path, ground_truth=ground_truth)
        sensor = loop.sensor
    elif cfg.perception == "noisy":
        sensor = NoisyRange(NoisyRangeParams(), seed=cfg.seed)
    else:
        sensor = TruthRange()
    veh = twin.config.vehicle
    resist_n = (0.0 if cfg.ideal else veh.aero.drag_coeff_n_s2_m2 * cfg.speed_mps ** 2
                + veh.tire.rolling_resistance * twin.total_mass_kg * 9.81)
    ff = resist_n * twin.wheel_radius_m / veh.powertrain.max_wheel_torque_nm
    driver = SpeedHoldDriver(cfg.speed_mps, feedforward_fraction=ff)

    steps_per_trace = int(round(cfg.trace_period_s / cfg.timestep_s))
    traces_per_control = int(round(cfg.control_period_s / cfg.trace_period_s))
    n_max = int(math.ceil(cfg.max_time_s / cfg.trace_period_s)) + 1
    rows = np.full((n_max, len(TRACE_COLUMNS)), np.nan)
    act = twin.actuation
    onset = stop_t = contact_t = None
    collision = False
    impact = 0.0
    end_reason = "timeout"
    out = None
    measured = stamp = math.nan
    pedal = throttle_pedal = 0.0
    n = 0
    x_mount0 = float(mount0[0])
    half_depth = 0.5 * ped_depth
    state = twin.read_state()
    sensor_s = control_s = physics_s = 0.0
    while True:
        t = twin.time_s
        speed = state[ST_SPEED]
        if curved:
            s_hint, _ = road.to_road(state[ST_MOUNT_X], state[ST_MOUNT_Y], s_hint)
            gap = s_ped - s_hint
        else:
            gap = ped_x - state[ST_MOUNT_X]
        if lateral is not None:
            s_c, lane_off = road.to_road(state[ST_CHASSIS_X], state[ST_CHASSIS_Y], s_hint)
            lane_yaw = road.centre_pose(s_c)[2]
            lane_k = road.curvature_1pm if (curved and s_c > road.lead_in_m) else 0.0
        if n % traces_per_control == 0:
            c0 = time.perf_counter()
            meas = sensor.poll(t, gap)
            c1 = time.perf_counter()
            sensor_s += c1 - c0
            if meas is not None:
                measured, stamp = meas.distance_m, meas.stamp_s
            out = ctl.update(meas, speed, t)
            control_s += time.perf_counter() - c1
            if out.braking:
                driver.release()
                if onset is None:
                    onset = t
            throttle = driver.update(speed, cfg.control_period_s) if driver.active else out.command.throttle
            if lateral is not None and speed >= LATERAL_HOLD_SPEED_MPS:
                dh = (state[ST_YAW] - float(lane_yaw) + math.pi) % (2.0 * math.pi) - math.pi
                steer = lateral.update(LateralMeasurement(lane_off, dh, lane_k, t), speed, twin.yaw_rate_rad_s,
                                       time_s=t).steering_wheel_angle_rad
            cmd = DbwCommand(brake=out.command.brake, throttle=throttle, steering_wheel_angle_rad=steer)
            twin.command(cmd)
            if on_command is not None:
                on_command(t, cmd)
            pedal = cmd.brake.value if cmd.brake.cmd_type == CmdType.PEDAL else 0.0
            throttle_pedal = cmd.throttle.value if cmd.throttle.cmd_type == CmdType.PEDAL else 0.0
        if curved:
            bumper = twin.bumper_pos()
            bumper_gap = s_ped - half_depth - road.to_road(float(bumper[0]), float(bumper[1]), s_hint)[0]
        else:
            bumper_gap = ped_x - half_depth - state[ST_BUMPER_X]
        act_state = act.state
        rows[n] = (t, state[ST_MOUNT_X] - x_mount0, speed, math.nan, gap, measured, stamp, bumper_gap,
                   out.reference_speed_mps, out.force_n, pedal, act_state[S_BRAKE_REQ], act_state[S_BRAKE],
                   throttle_pedal, act_state[S_THROTTLE], state[ST_PITCH], state[ST_WHEEL_FL],
                   state[ST_WHEEL_FR], state[ST_WHEEL_RL], state[ST_WHEEL_RR], lane_off, steer)
        n += 1
        if bumper_gap < 1.0:
            yaw = state[ST_YAW]
            off = twin.body_centre_offset_m
            centre = (state[ST_CHASSIS_X] + off * math.cos(yaw), state[ST_CHASSIS_Y] + off * math.sin(yaw))
            if footprints_overlap(centre, yaw, (ped_x, ped_y), ped_depth, ped_width, road_yaw):
                collision, impact, contact_t, end_reason = True, abs(speed), t, "collision"
                break
        if stop_t is None and t > 0.0 and abs(speed) < STOPPED_SPEED_MPS:
            stop_t = t
        if stop_t is not None and t - stop_t >= 1.0:
            end_reason = "stopped"
            break
        if gap < -LENGTH_M:
            end_reason = "passed"
            break
        if n >= n_max:
            break
        p0 = time.perf_counter()
        twin.step(steps_per_trace)
        physics_s += time.perf_counter() - p0
        state = twin.read_state()
    if loop is not None:
        loop.close()
    trace = rows[:n]
    speed_col = trace[:, TRACE_COLUMNS.index("speed_mps")]
    trace[:, TRACE_COLUMNS.index("accel_mps2")] = (np.gradient(speed_col, cfg.trace_period_s)
                                                   if n > 1 else 0.0)
    stages = {"physics_s": physics_s, "sensor_s": sensor_s, "control_s": control_s}
    return BrakeRun(cfg, trace, (ped_x, ped_y), onset, stop_t, collision, impact, contact_t, end_reason,
                    time.perf_counter() - wall0, twin.total_mass_kg, twin.effective_mass_kg, loop, stages)
