"""The braking controller's range from one perception result: the nearest pedestrian in the car's path.

Pure (runs on the car): used by the twin's camera range source and by the vehicle-mode loop.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Optional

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
