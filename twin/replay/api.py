"""One replay, as ``twin replay`` runs it: the configuration, the stage, the commands, the comparison, the files."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional

from twin.replay.compare import Comparison, compare
from twin.replay.outputs import write_outputs
from twin.replay.run import choose_stage, replay_car, replay_controllers, replay_perception
from twin.replay.sources import CarLog, ReplayError, TwinLog

TWIN_OVERRIDES = ("stop_distance_m", "kp", "kd", "k", "derivative", "controller", "tracker", "latency",
                  "fixed_latency_s")
"""BrakeScenario fields a replay of a braking log (``twin brake``, ``twin hil``) may change (the rest is fixed by
the logged run)."""
NCAP_OVERRIDES = ("stop_distance_m", "kp", "kd", "k", "derivative", "controller")
"""BrakeScenario fields of the NCAP runner's braking controller a replay of a ``twin scenario run`` log may change
(its controllers stage has no perception: ``tracker`` and the latency model are not replayed)."""
LANE_OVERRIDES = {"kp": "kp", "kd": "kd", "k": "k_r"}
"""Override (named as the BrakeScenario field of the shared option) → the
:class:`~twin.scenarios.lane.LaneScenario` gain it changes on a ``twin lane`` log: the lateral controller's outer
P and D gains and its inner yaw-rate gain."""


def allowed_overrides(log: TwinLog) -> tuple:
    """The override fields (BrakeScenario names) a replay of ``log`` takes."""
    if log.command == "lane":
        return tuple(LANE_OVERRIDES)
    if log.command == "scenario":
        return NCAP_OVERRIDES
    return TWIN_OVERRIDES


def _config_error(log: TwinLog, what: str, err) -> ReplayError:
    n = err.error_count() if hasattr(err, "error_count") else 1
    return ReplayError(f"LOG {str(log.path)!r}: the twin.run config is not {what} ({n} field error(s))")


def twin_config(log: TwinLog, overrides: Mapping[str, object]):
    """The configuration the controllers of ``log`` are built from, with ``overrides`` (field → value).

    ``twin brake`` and ``twin hil`` logs: the logged :class:`~twin.scenarios.braking.BrakeScenario`.
    ``twin lane`` logs: the logged :class:`~twin.scenarios.lane.LaneScenario` (``overrides`` keys ``kp``, ``kd``,
    ``k`` change its ``kp``, ``kd``, ``k_r``: :data:`LANE_OVERRIDES`). ``twin scenario run`` logs: the
    BrakeScenario of the braking controller the NCAP runner builds for the logged scenario file and parameters
    (:func:`ncap_brake_config`).

    Parameters
    ----------
    log : TwinLog
        The opened log.
    overrides : mapping
        BrakeScenario field → value; the fields :func:`allowed_overrides` gives for the log's kind.

    Raises
    ------
    ValueError
        An override the log's kind does not take, or the merged configuration is invalid (pydantic's error: the
        caller names the options).
    ReplayError
        The logged configuration is not one of the log's kind (or, NCAP, its scenario file cannot be loaded).
    """
    from pydantic import ValidationError
    bad = sorted(set(overrides) - set(allowed_overrides(log)))
    if bad:
        raise ValueError(f"{', '.join(bad)}: fixed by the logged run")
    if log.command == "lane":
        from twin.scenarios.lane import LaneScenario
        try:
            logged = LaneScenario.model_validate(log.config)
        except ValidationError as err:
            raise _config_error(log, "a `twin lane` run's", err) from None
        return LaneScenario.model_validate({**logged.model_dump(),
                                            **{LANE_OVERRIDES[k]: v for k, v in overrides.items()}})
    from twin.scenarios.braking import BrakeScenario
    if log.command == "scenario":
        logged = ncap_brake_config(log)
    else:
        try:
            logged = BrakeScenario.model_validate(log.config)
        except ValidationError as err:
            raise _config_error(log, "a braking run's", err) from None
    return BrakeScenario.model_validate({**logged.model_dump(), **dict(overrides)})



SHIPPED_NCAP = Path(__file__).resolve().parents[2] / "assets" / "ncap"
"""The Euro NCAP scenario files shipped with this checkout."""


def shipped_scenario(path: Path) -> Path:
    """``path``, or where this checkout ships the same file when ``path`` is gone and lies under some
    ``assets/ncap/`` (a log recorded in another checkout or on another machine)."""
    if path.is_file():
        return path
    parts = path.parts
    for k in range(len(parts) - 1, 0, -1):
        if parts[k - 1] == "assets" and parts[k] == "ncap":
            local = SHIPPED_NCAP.joinpath(*parts[k + 1:])
            return local if local.is_file() else path
    return path


def ncap_brake_config(log: TwinLog):
    """The :class:`~twin.scenarios.braking.BrakeScenario` of the braking controller node
    (:class:`~controllers.dbw.controller_node.BrakeTestController`) that
    :class:`~twin.scenarios.ncap.runner.NcapTask` builds for the run of a ``twin scenario run`` log: the logged
    scenario file loaded with the logged parameters, the twin of its plan, the runner's own construction (test
    speed, stop distance from the bumper, seed), and the logged ``controller``.

    Raises
    ------
    ReplayError
        The logged config lacks a key, or its scenario file is missing or no longer loads.
    """
    cfg = log.config
    missing = [k for k in ("scenario_file", "parameters", "aeb", "seed", "controller") if k not in cfg]
    if missing:
        raise ReplayError(f"LOG {str(log.path)!r}: the twin.run config is not a `twin scenario run` run's "
                          f"(no {', '.join(missing)})")
    params, seed, controller = cfg["parameters"], cfg["seed"], cfg["controller"]
    if (not isinstance(params, dict) or isinstance(seed, bool) or not isinstance(seed, int)
            or not (controller is None or isinstance(controller, str))):
        raise ReplayError(f"LOG {str(log.path)!r}: the twin.run config's parameters, seed or controller is not "
                          f"an object, an integer and a string or null")
    path = shipped_scenario(Path(str(cfg["scenario_file"])))
    if not path.is_file():
        raise ReplayError(f"LOG {str(log.path)!r}: its scenario file {str(path)!r} is not found (the NCAP replay "
                          f"rebuilds the runner's controller from it)")
    from twin.scenarios.braking import BrakeScenario
    from twin.scenarios.ncap.errors import ScenarioError
    from twin.scenarios.ncap.runner import NcapTask, make_plan, twin_config as ncap_twin_config
    from twin.scenarios.ncap.xosc import load_scenario
    from twin.sim import Twin
    try:
        plan = make_plan(load_scenario(path, params))
    except (ScenarioError, ValueError, OSError) as err:
        raise ReplayError(f"LOG {str(log.path)!r}: its scenario file {str(path)!r} with the logged parameters "
                          f"does not load now: {' '.join(str(err).split())}") from None
    twin = Twin(ncap_twin_config(plan))
    twin.reset(speed_mps=plan.speed_mps)
    # the controller as the runner builds it; perception "truth" builds no camera (the node does not depend on
    # it), controller None imports no plug-in (the logged one is set below)
    node_cfg = NcapTask(twin, plan, True, "truth", seed, None).node.cfg
    return BrakeScenario.model_validate({**node_cfg.model_dump(), "controller": controller})


def replay(log, cfg, stage: str, out: Path, tolerance: Optional[dict] = None, plots: bool = True,
           models=None, rig_kwargs: Optional[dict] = None, perception_deadline_s: float = 0.5,
           deadline_s: float = 0.1) -> dict:
    """Replay ``log`` (:func:`twin.replay.sources.open_log`) with ``cfg`` and write the outputs into ``out``.

    Parameters
    ----------
    log : TwinLog or CarLog
        The opened log.
    cfg : BrakeScenario or LaneScenario
        The configuration the controllers are built from (a twin log's, with overrides: :func:`twin_config`; a
        ``twin lane`` log's is a LaneScenario).
    stage : {"auto", "controllers", "perception"}
        What to replay (:func:`twin.replay.run.choose_stage`).
    out : Path
        Output folder (replaced atomically).
    tolerance : dict, optional
        Signal → largest allowed |diff| (others: :data:`~twin.replay.compare.DEFAULT_TOLERANCES`).
    plots : bool
        Write ``replay.png``.
    models : (detector, box3d) or ModelChoice, optional
        Perception models, loaded or to load (:mod:`twin.sensors.models`; default: the shipped ones); the
        perception stage records them under ``models`` (path, sha256, family, input size, class).
    rig_kwargs : dict, optional
        Car drives: the camera pose (:class:`~twin.scene.compose.CameraRig` fields except the size).
    perception_deadline_s, deadline_s : float
        Car drives: the vehicle loop's perception deadline and the bridge's command deadline, s.

    Returns
    -------
    dict
        The summary written to ``replay.json``.
    """
    stage = choose_stage(log, stage)
    info: dict = {}
    record = None
    if stage == "perception":
        from twin.sensors.models import as_loaded, models_record
        loaded = as_loaded(models)
        record = models_record(*loaded)
        if not isinstance(log, CarLog):
            models = loaded
    if isinstance(log, CarLog):
        logged, replayed, info = replay_car(log, cfg, rig_kwargs or {}, perception_deadline_s, deadline_s,
                                            tracker=cfg.tracker, models=models)
    else:
        logged = log.commands
        if stage == "perception":
            replayed, info = replay_perception(log, cfg, models)
        else:
            replayed = replay_controllers(log, cfg)
    cmp: Comparison = compare(logged, replayed, tolerance)
    summary = {"log": str(log.path), "log_kind": log.kind, "stage": stage, **cmp.summary(),
               "malformed": log.malformed.as_dict(), "malformed_total": log.malformed.total,
               "malformed_examples": log.malformed.examples, "stage_info": info,
               "config": cfg.model_dump(mode="json")}
    if record is not None:
        summary["models"] = record
    if isinstance(log, TwinLog):
        summary["logged_command"] = log.metadata.get("command")
    write_outputs(out, summary, cmp, plots=plots, title=f"{log.kind} log, stage {stage}")
    return summary


__all__ = ["replay", "twin_config", "allowed_overrides", "ncap_brake_config", "ReplayError"]
