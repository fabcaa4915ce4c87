"""Closed-loop braking runs: the paper's test, the analytic cross-check, gain sweep, noisy ranging."""
import numpy as np
import pytest
from scipy import signal

from controllers.longitudinal import closed_loop_tf
from twin.metrics import brake_metrics
from twin.scenarios.braking import BrakeScenario, run_brake


def test_paper_reproduction_truth(paper_twin):
    m = brake_metrics(run_brake(BrakeScenario(), paper_twin))
    assert m["final_gap_m"] == pytest.approx(5.0, abs=0.25)
    assert not m["collision"]
    assert m["end_reason"] == "stopped"
    assert 10.0 < m["brake_onset_gap_m"] < 25.0
    assert 2.0 < m["peak_decel_mps2"] < 7.0


def test_ideal_run_follows_the_derived_closed_loop():
    """From brake onset on, the --ideal twin is the linear loop m·ẍ = u, u = K(Kp(r − x) − (1 + Kd)ẋ)."""
    from twin.scenarios.braking import scene_for
    from twin.sim import Twin
    cfg = BrakeScenario(ideal=True)
    run = run_brake(cfg, Twin(scene_for(cfg)))
    t, x, v, gap = (run.column(c) for c in ("time_s", "position_m", "speed_mps", "gap_m"))
    i0 = int(np.searchsorted(t, run.brake_onset_time_s))
    # the twin's translational inertia includes the wheels' spin inertia (m + ΣI/R²)
    m, k, kp, kd = run.effective_mass_kg, cfg.k, cfg.kp, cfg.kd
    a = np.array([[0.0, 1.0], [-k * kp / m, -k * (1.0 + kd) / m]])
    b = np.array([[0.0], [k * kp / m]])
    c, d = np.array([[1.0, 0.0]]), np.zeros((1, 1))
    # this state-space is the paper_notes.md closed loop (its denominator, not the printed one)
    _, den = signal.ss2tf(a, b, c, d)
    num_ref, den_ref = closed_loop_tf(kp, kd, k, m)
    assert np.allclose(den, np.array(den_ref) / den_ref[0])
    stop_point = x[i0] + gap[i0] - cfg.stop_distance_m
    tt = t[i0:] - t[i0]
    _, y, _ = signal.lsim((a, b, c, d), np.full_like(tt, stop_point), tt, X0=[x[i0], v[i0]])
    err = y - x[i0:]
    travelled = x[-1] - x[i0]
    assert np.sqrt(np.mean(err ** 2)) <= 0.01 * travelled
    # the loop stayed linear: the controller braked (u < 0) from onset until the car stopped
    moving = run.column("speed_mps")[i0:] > 0.05
    assert run.column("force_n")[i0:][moving].max() <= 0.0


def test_kp_sweep_peak_decel_rises_and_stops_agree(paper_twin):
    """At 4 m/s no gain asks for more than the DBW's 3412 N·m, so the peak follows Kp."""
    results = [brake_metrics(run_brake(BrakeScenario(kp=kp, speed_mps=4.0), paper_twin))
               for kp in (0.4, 0.6, 0.8, 1.0, 1.2)]
    peaks = [r["peak_decel_mps2"] for r in results]
    assert all(b > a + 0.3 for a, b in zip(peaks, peaks[1:])), peaks
    finals = [r["final_gap_m"] for r in results]
    assert max(finals) - min(finals) <= 0.25
    assert all(abs(f - 5.0) <= 0.25 for f in finals)


def test_kp_sweep_at_paper_speed_saturates_at_the_brake_limit(paper_twin):
    """At 8.13 m/s, Kp ≥ 0.6 already asks for the 3412 N·m limit: peaks rise, then sit at ≈ 5.9 m/s²."""
    results = [brake_metrics(run_brake(BrakeScenario(kp=kp), paper_twin)) for kp in (0.4, 0.6, 0.8, 1.0, 1.2)]
    peaks = [r["peak_decel_mps2"] for r in results]
    assert peaks[1] > peaks[0] + 1.0
    assert all(b >= a - 0.05 for a, b in zip(peaks, peaks[1:])), peaks
    assert max(peaks) <= 3412.0 / 0.33 / 1725.0 + 0.3  # brake limit / wheel radius / mass
    finals = [r["final_gap_m"] for r in results]
    assert max(finals) - min(finals) <= 0.25 and all(abs(f - 5.0) <= 0.25 for f in finals)


def test_noisy_perception_twenty_seeds_in_path(paper_twin):
    for seed in range(20):
        m = brake_metrics(run_brake(BrakeScenario(perception="noisy", seed=seed, pedestrian_in_path=True), paper_twin))
        assert not m["collision"], seed
        assert m["final_gap_m"] >= 3.5, (seed, m["final_gap_m"])
        assert m["measured_range_rmse_m"] > 0.05  # the noise is really there


def test_same_seed_same_metrics(paper_twin):
    cfg = BrakeScenario(perception="noisy", seed=7)
    a, b = (brake_metrics(run_brake(cfg, paper_twin)) for _ in range(2))
    for m in (a, b):
        for k in ("wall_time_s", "real_time_factor"):
            m.pop(k)
    assert a == b
    c = brake_metrics(run_brake(cfg.model_copy(update={"seed": 8}), paper_twin))
    assert c["final_gap_m"] != a["final_gap_m"]


def test_in_path_collision_is_detected(paper_twin):
    """Too little safety distance for the bumper-to-mount offset: the car hits a pedestrian in its path."""
    m = brake_metrics(run_brake(BrakeScenario(pedestrian_in_path=True, stop_distance_m=1.0), paper_twin))
    assert m["collision"] and m["impact_speed_mps"] > 0.0
    assert m["final_bumper_gap_m"] <= 0.05
    clear = brake_metrics(run_brake(BrakeScenario(pedestrian_in_path=False, stop_distance_m=1.0), paper_twin))
    assert not clear["collision"] and clear["final_bumper_gap_m"] < 0.0  # beside the car: passes it safely


@pytest.mark.parametrize("kwargs,field", [({"speed_mps": -1.0}, "speed_mps"), ({"stop_distance_m": 40.0}, "stop"),
                                          ({"kp": float("nan")}, "kp"), ({"colour": "red"}, "colour"),
                                          ({"timestep_s": 0.003}, "integer multiple")])
def test_bad_scenarios_are_refused(kwargs, field):
    with pytest.raises(ValueError, match=field):
        BrakeScenario(**kwargs)


def test_the_pedestrian_stands_the_distance_ahead_of_the_mount(paper_twin):
    from twin.scenarios.braking import place_pedestrian
    paper_twin.reset(speed_mps=8.0)
    mount = paper_twin.mount_pos()
    beside = place_pedestrian(paper_twin, BrakeScenario(pedestrian_distance_m=25.0))
    assert beside.x_m == pytest.approx(mount[0] + 25.0) and beside.y_m == pytest.approx(mount[1])
    assert abs(beside.y_m) > 0.1                                     # the roof-rack mount is off the centre line
    assert np.isnan(beside.s_m)                                      # a straight road: gaps in x
    assert (beside.width_m, beside.depth_m) == paper_twin.pedestrians.target_dims(0)[1:]   # the ISO target
    in_path = place_pedestrian(paper_twin, BrakeScenario(pedestrian_in_path=True))
    assert in_path.y_m == 0.0
    assert paper_twin.pedestrians.specs[0].motion.start == (in_path.x_m, 0.0)
    place_pedestrian(paper_twin, BrakeScenario(perception="camera"))
    assert paper_twin.pedestrians.specs[0].motion.heading_rad == pytest.approx(np.pi)   # faces the camera


def test_an_on_command_hook_sees_every_applied_command_and_its_error_ends_the_run(paper_twin):
    seen = []
    run = run_brake(BrakeScenario(), paper_twin, on_command=lambda t, cmd: seen.append((t, cmd)))
    times = [t for t, _ in seen]
    assert len(seen) == (len(run.trace) + 1) // 2                  # 50 Hz commands, 100 Hz trace
    assert times == pytest.approx(list(run.column("time_s")[::2]))
    assert any(cmd.brake.value > 0.0 for _, cmd in seen)

    def boom(t, cmd):
        if t > 0.1:
            raise RuntimeError("bus gone")
    with pytest.raises(RuntimeError, match="bus gone"):
        run_brake(BrakeScenario(), paper_twin, on_command=boom)


@pytest.mark.parametrize("radius_m", [10.0, -19.9, 6000.0])
def test_radius_is_checked_on_a_straight_road_too(radius_m):
    with pytest.raises(ValueError, match="allowed 20 ≤ \\|radius\\| ≤ 5000 m"):
        BrakeScenario(radius_m=radius_m)
