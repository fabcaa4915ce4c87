"""The braking controller's range from one perception result: the nearest pedestrian in the car's path.

Pure (runs on the car): used by the twin's camera range source and by the vehicle-mode loop.
:func:`conflict_range` is the one in use: it converts the frame's tracks to
:class:`~controllers.aeb.PedestrianEstimate` and asks :class:`~controllers.aeb.PathConflictPredictor` for
the nearest conflict on the car's course (straight or curved, pedestrians moving or standing).
:func:`nearest_in_path_range` is the older straight-road gate (a fixed half-width about the centre line),
kept for compatibility.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Optional

import numpy as np

from controllers.aeb import AebConfig, PathConflictPredictor, PedestrianEstimate
from controllers.longitudinal import RangeMeasurement

if TYPE_CHECKING:  # only for the annotation: the gate reads the result's tracks and observations
    from perception.pipeline import FrameResult


def nearest_in_path_range(res: FrameResult, stamp_s: float, mount_x_m: float, half_width_m: float,
                          use_tracks: bool) -> Optional[RangeMeasurement]:
    """The range the braking controller gets from one frame's result: the nearest pedestrian ahead of the
    sensor mount within ``half_width_m`` of the car's centre line, measured from the mount (m).

    With ``use_tracks`` the tracker's tracks are used (with their range rate), else the frame's fused
    observations; None when nothing qualifies.
    """
    if use_tracks:
        cands = [tr for tr in res.tracks if tr.longitudinal_m > mount_x_m and abs(tr.lateral_m) <= half_width_m]
        if not cands:
            return None
        tr = min(cands, key=lambda c: c.longitudinal_m)
        return RangeMeasurement(tr.longitudinal_m - mount_x_m, stamp_s, tr.var_longitudinal_m2,
                                tr.longitudinal_rate_mps)
    cands = [o for o in res.observations if o.position_car_m is not None
             and o.position_car_m[0] > mount_x_m and abs(o.position_car_m[1]) <= half_width_m]
    if not cands:
        return None
    o = min(cands, key=lambda c: c.position_car_m[0])
    return RangeMeasurement(float(o.position_car_m[0] - mount_x_m), stamp_s, float(o.cov_car_m2[0, 0]))


def pedestrian_estimates(res: FrameResult, mount_x_m: float, mount_y_m: float, use_tracks: bool
                         ) -> tuple[list[PedestrianEstimate], list]:
    """One frame's pedestrians as :class:`~controllers.aeb.PedestrianEstimate` in the mount frame.

    Parameters
    ----------
    res : FrameResult
        The perception result (tracks and observations in the car frame, origin the chassis).
    mount_x_m, mount_y_m : float
        The sensor mount in the car frame, m (the estimates' origin).
    use_tracks : bool
        Use the tracker's confirmed tracks (position, ground velocity and their variances), else the
        frame's fused observations (no velocity: taken as standing, position variance the larger
        eigenvalue of their covariance).

    Returns
    -------
    estimates : list of PedestrianEstimate
    sources : list
        The track or observation each estimate came from, in the same order.
    """
    ests, srcs = [], []
    if use_tracks:
        for tr in res.tracks:
            ests.append(PedestrianEstimate(tr.longitudinal_m - mount_x_m, tr.lateral_m - mount_y_m,
                                           tr.velocity_x_mps, tr.velocity_y_mps, max(0.0, tr.var_position_m2),
                                           max(0.0, tr.var_velocity_m2s2)))
            srcs.append(tr)
        return ests, srcs
    for o in res.observations:
        if o.position_car_m is None:
            continue
        var = float(np.linalg.eigvalsh(np.asarray(o.cov_car_m2, dtype=float)[:2, :2])[-1])
        ests.append(PedestrianEstimate(float(o.position_car_m[0] - mount_x_m), float(o.position_car_m[1] - mount_y_m),
                                       0.0, 0.0, max(0.0, var), 0.0))
        srcs.append(o)
    return ests, srcs


def conflict_range(res: FrameResult, stamp_s: float, mount_x_m: float, mount_y_m: float,
                   predictor: PathConflictPredictor, speed_mps: float, yaw_rate_rad_s: float,
                   curvature_1pm: Optional[float], use_tracks: bool) -> Optional[RangeMeasurement]:
    """The range the braking controller gets from one frame's result: the nearest path conflict
    (:class:`~controllers.aeb.PathConflictPredictor`), as a distance along the car's course from the mount.

    With ``use_tracks`` the variance and range rate are the conflicting track's longitudinal ones (as
    for :func:`nearest_in_path_range`); from an observation, its longitudinal variance and no rate.
    None when no pedestrian conflicts.
    """
    ests, srcs = pedestrian_estimates(res, mount_x_m, mount_y_m, use_tracks)
    c = predictor.nearest(ests, speed_mps, yaw_rate_rad_s, curvature_1pm)
    if c is None:
        return None
    src = srcs[c.index]
    if use_tracks:
        return RangeMeasurement(c.distance_m, stamp_s, src.var_longitudinal_m2, src.longitudinal_rate_mps)
    return RangeMeasurement(c.distance_m, stamp_s, float(src.cov_car_m2[0, 0]))


def aeb_config_for_corridor(car_half_width_m: float, corridor_half_width_m: float, front_x_m: float,
                            mount_x_m: float, mount_y_m: float, **kw) -> AebConfig:
    """The :class:`~controllers.aeb.AebConfig` whose swept path is ``corridor_half_width_m`` wide each side
    of the centre line (margin = corridor − car half-width, at least 0), for a car whose front bumper is at
    ``front_x_m`` and whose sensor mount is at (``mount_x_m``, ``mount_y_m``) in the car frame, m.

    The paper's test brakes for a pedestrian standing in line with the mount, 1.40 m right of the centre
    line and so clear of the car: a 2.5 m corridor (today's gate) keeps it in the path.
    """
    return AebConfig(car_half_width_m=car_half_width_m, margin_m=max(0.0, corridor_half_width_m - car_half_width_m),
                     front_from_mount_m=front_x_m - mount_x_m, centre_y_from_mount_m=-mount_y_m, **kw)
