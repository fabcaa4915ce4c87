"""Physics checks of the twin against closed-form models."""
from dataclasses import replace

import math

import numpy as np
import pytest

from controllers.dbw import CmdType, DbwCommand, PedalCommand
from twin.scene.compose import SceneSpec
from twin.scene.road import RoadSpec
from twin.sim import Twin, TwinConfig
from twin.vehicle.actuation import BrakeParams
from twin.vehicle.spec import VehicleSpec
from twin.vehicle.tire import SURFACES, magic_formula

G = 9.81


def _run_until_stopped(tw: Twin, max_s: float) -> None:
    for _ in range(int(max_s / (10 * tw.dt))):
        tw.step(10)
        if tw.speed_mps < 0.01:
            break


@pytest.mark.parametrize("name,speed", [("snow", 15.0), ("ice", 8.0), ("snow", 25.0)])
def test_locked_wheel_stop_distance(name, speed):
    """Full DBW brake torque locks all four wheels on snow and ice: d ≈ v²/(2·μ·g)."""
    spec = VehicleSpec(brake=BrakeParams(dead_time_s=0.0, lag_s=0.0))
    tw = Twin(TwinConfig(scene=SceneSpec(road=RoadSpec(length_m=50)), vehicle=spec, surface=name))
    tw.reset(speed_mps=speed)
    tw.command(DbwCommand(brake=PedalCommand(CmdType.TORQUE, 3412.0)))
    x0 = tw.chassis_pos()[0]
    tw.step(int(0.5 / tw.dt))
    # locked: contact-patch speed of every wheel under 2 % of the car's speed
    assert np.all(np.abs(tw.wheel_speeds_rad_s()) * tw.wheel_radius_m < 0.02 * tw.speed_mps), "wheels must lock"
    _run_until_stopped(tw, 60.0)
    distance = tw.chassis_pos()[0] - x0
    mu = SURFACES[name].mu
    expected = speed ** 2 / (2 * mu * G)
    assert distance == pytest.approx(expected, rel=0.10)
    # and closer still to the sliding friction of the Magic Formula at slip −1
    s = SURFACES[name]
    mu_slide = mu * float(magic_formula(1.0, s.b, s.c, s.e))
    assert distance == pytest.approx(speed ** 2 / (2 * mu_slide * G), rel=0.06)


def test_coast_down_matches_drag_and_rolling_resistance():
    tw = Twin(TwinConfig(scene=SceneSpec(road=RoadSpec(length_m=50))))
    v0, duration = 25.0, 30.0
    tw.reset(speed_mps=v0)
    tw.step(int(duration / tw.dt))
    spec = tw.config.vehicle
    c = spec.aero.drag_coeff_n_s2_m2
    a = spec.tire.rolling_resistance * tw.total_mass_kg * G
    m = tw.effective_mass_kg
    # m·dv/dt = −(a + c·v²)  →  v(t) = √(a/c)·tan(atan(v0·√(c/a)) − √(a·c)·t/m)
    v_model = math.sqrt(a / c) * math.tan(math.atan(v0 * math.sqrt(c / a)) - math.sqrt(a * c) * duration / m)
    lost, lost_model = v0 - tw.speed_mps, v0 - v_model
    assert lost == pytest.approx(lost_model, rel=0.05)
    assert 4.0 < lost_model < 10.0  # the check is not trivially small


def test_brake_hold_prevents_creep_and_creep_exists_without_it(paper_twin):
    tw = paper_twin
    tw.reset(speed_mps=0.0)
    tw.command(DbwCommand())
    tw.step(int(3.0 / tw.dt))
    assert tw.speed_mps > 0.1, "in Drive with no brake the hybrid creeps"
    tw.reset(speed_mps=0.0)
    tw.command(DbwCommand(brake=PedalCommand(CmdType.TORQUE, 530.0)))
    tw.actuation.reset(brake_torque_nm=530.0)  # the hold is already on when the car comes to rest
    x0 = tw.chassis_pos()[0]
    tw.step(int(5.0 / tw.dt))
    assert abs(tw.chassis_pos()[0] - x0) < 1e-4
    assert np.all(np.abs(tw.wheel_speeds_rad_s()) < 1e-3)


def test_brake_dead_time_and_lag(paper_twin):
    tw = paper_twin
    brake = tw.config.vehicle.brake
    tw.reset(speed_mps=10.0)
    tw.command(DbwCommand(brake=PedalCommand(CmdType.TORQUE, 2000.0)))
    n_dead = int(round(brake.dead_time_s / tw.dt))
    tw.step(n_dead)
    assert tw.actuation.brake_torque_nm == pytest.approx(0.0, abs=1e-9)
    tw.step(int(round(brake.lag_s / tw.dt)))
    assert tw.actuation.brake_torque_nm == pytest.approx(2000.0 * (1 - math.exp(-1)), rel=0.02)
    assert tw.actuation.brake_nm[0] == pytest.approx(0.5 * brake.front_share * tw.actuation.brake_torque_nm)


def test_zero_lag_and_dead_time_follow_the_command_at_once():
    spec = VehicleSpec(brake=BrakeParams(dead_time_s=0.0, lag_s=0.0))
    tw = Twin(TwinConfig(scene=SceneSpec(road=RoadSpec(length_m=50)), vehicle=spec))
    tw.reset(speed_mps=5.0)
    tw.command(DbwCommand(brake=PedalCommand(CmdType.PEDAL, 0.283)))
    tw.step(1)
    assert tw.actuation.brake_torque_nm == pytest.approx(1832.0)


@pytest.mark.parametrize("field,value", [("dead_time_s", -0.1), ("lag_s", math.nan), ("front_share", 1.5),
                                         ("max_torque_nm", 4000.0)])
def test_bad_brake_parameters_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        replace(BrakeParams(), **{field: value})


def test_throttle_accelerates_front_wheel_drive(paper_twin):
    tw = paper_twin
    tw.reset(speed_mps=5.0)
    tw.command(DbwCommand(throttle=PedalCommand(CmdType.PERCENT, 0.5)))
    tw.step(int(2.0 / tw.dt))
    assert tw.speed_mps > 7.0
    w = tw.wheel_speeds_rad_s() * tw.wheel_radius_m
    assert w[0] > w[2] and w[1] > w[3], "driven front wheels slip ahead of the rear ones"
