"""Per-run verdicts for the car-to-pedestrian AEB runs: Euro NCAP band, FMVSS No. 127, UN R152.

One run's flat metrics (as ``twin.scenarios.ncap.runner.run_concrete`` returns them, or one row of the
sweep's ``results.csv``) become a JSON-able verdict: the impact speed in both units, the speed
reduction, the Euro NCAP 2026 colour band computed by the Euro NCAP rating calculator itself
(``euroncap-rating-2026``), and the pass / fail / not-applicable outcome against the FMVSS No. 127
and UN R152 pedestrian requirements.

Euro NCAP band
--------------
The calculator (``euroncap_rating_2026/crash_avoidance/matrix_processing.py``,
``ComputedTestPoint._compute_color_logic``, table ``mitigation_or_avoidance_thresholds``, version
5.4.9) places the measured relative impact speed ``v_rel_impact`` [km/h] of a CPNA / CPFA / CPNCO /
CPLA (AEB) point in a band that depends on the test's ego (VUT) speed; bands are half open with
Green the single point ``v = 0`` (``get_band_color(..., half_open=True, degenerate_first=True)``)::

    VUT speed      Green   Yellow        Orange         Brown          Red
    10, 20 km/h    v = 0   -             -              -              v > 0
    30 km/h        v = 0   -             -              0 < v < 10     v >= 10
    40 km/h        v = 0   -             0 < v < 10     10 <= v < 20   v >= 20
    >= 50 km/h     v = 0   0 < v < 10    10 <= v < 20   20 <= v < 30   v >= 30

:func:`verdict` does not copy this table: it builds the calculator's own ``TestPoint`` /
``ComputedTestPoint`` and reads back its ``measured_color`` (the band with no tolerance; the 2 km/h
tolerance of Frontal Collisions v1.2 sec 4.2.4 only decides whether a prediction was right).
The calculator only knows the grid speeds (10, 20, 30, 40 km/h and anything from 50 km/h up); an ego
speed that is not within 0.5 km/h of a multiple of 10 km/h between 10 and 80 km/h gets ``band: None``.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional

KPH_PER_MPS = 3.6

#: Keys :func:`verdict` needs in a run's metrics.
REQUIRED_KEYS = ("scenario_id", "ego_speed_kph", "impact_location_pct", "lighting", "collision",
                 "impact_speed_mps")

#: Pedestrian tests the verdicts cover (Euro NCAP 2026 names).
PEDESTRIAN_TESTS = ("CPNA", "CPFA", "CPNCO", "CPLA")

#: Euro NCAP grid speeds the calculator has a band table for (CPLA runs up to 80 km/h).
GRID_SPEEDS_KPH = (10, 20, 30, 40, 50, 60, 70, 80)

# FMVSS No. 127 (49 CFR 571.127, final rule 89 FR 39686, 9 May 2024), pedestrian AEB, S5.2.3 with its
# test table (Table 2 to S5.2.3) and the procedures of S8.3 (crossing path), S8.4 (stationary) and
# S8.5 (moving along the path). The rows below are the ones a Euro NCAP test maps onto:
# (scenario, overlaps [% of width], lowest and highest subject speed [km/h], lightings).
# CPNA = adult crossing from the right (nearside) at 5 km/h, 25 % and 50 % overlap, 10-60 km/h,
#        daylight; the 50 % overlap also at night (lower and upper beam).
# CPNCO = child crossing from the right behind parked vehicles at 5 km/h, 50 %, 10-50 km/h, daylight.
# CPFA = adult running from the left (farside) at 8 km/h, 50 %, 10-60 km/h, daylight and night.
# CPLA = adult walking along the path at 5 km/h, 25 %, 10-65 km/h, daylight and night.
FMVSS127_CONDITIONS = {
    "CPNA": ({25: ("Sunny",), 50: ("Sunny", "Night")}, 10.0, 60.0,
             "S5.2.3, S8.3 crossing path from the right (adult, 5 km/h)"),
    "CPNCO": ({50: ("Sunny",)}, 10.0, 50.0,
              "S5.2.3, S8.3 crossing path from the right, obstructed (child, 5 km/h)"),
    "CPFA": ({50: ("Sunny", "Night")}, 10.0, 60.0,
             "S5.2.3, S8.3 crossing path from the left (adult running, 8 km/h)"),
    "CPLA": ({25: ("Sunny", "Night")}, 10.0, 65.0,
             "S5.2.3, S8.5 moving along the path (adult, 5 km/h)"),
}

# UN R152 01 series (AEBS for M1 and N1), car-to-pedestrian scenario: para 5.2.2.4, maximum relative
# impact speed for M1 (laden and unladen alike), test of para 6.6: a pedestrian target crossing at
# 5 km/h perpendicular to the path, struck at 50 % of the vehicle width, subject speed 20-60 km/h,
# daylight (para 6.1, ambient illuminance of at least 1000 lux). The 01 series (proposal
# ECE/TRANS/WP.29/GRVA/2019/16 as amended by GRVA-04-10, adopted as ECE/TRANS/WP.29/2020/10) requires for
# the car-to-pedestrian scenario the same maximum impact speeds as for car-to-car (GRVA-04-10's stated aim);
# the values below are the M1 car-to-car ones as the implementer knew them, not checked against the adopted
# text here. Between listed speeds the limit is interpolated linearly (our convention).
R152_M1_PEDESTRIAN_MAX_IMPACT_KPH = (
    (20.0, 0.0), (25.0, 0.0), (30.0, 0.0), (35.0, 0.0), (40.0, 0.0),
    (42.0, 10.0), (45.0, 15.0), (50.0, 25.0), (55.0, 30.0), (60.0, 35.0),
)
R152_SECTION = "UN R152 01 series para 5.2.2.4 (M1), test para 6.6: pedestrian crossing at 5 km/h, 50 % impact point"


def _number(metrics: Mapping[str, Any], key: str) -> float:
    try:
        value = float(metrics[key])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"metrics[{key!r}] = {metrics[key]!r} is not a number") from exc
    if math.isnan(value):
        raise ValueError(f"metrics[{key!r}] is NaN")
    return value


def _bool(value: Any, key: str) -> bool:
    if isinstance(value, str):
        text = value.strip().lower()
        if text in ("true", "1", "yes"):
            return True
        if text in ("false", "0", "no"):
            return False
        raise ValueError(f"metrics[{key!r}] = {value!r} is not a boolean")
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"metrics[{key!r}] = {value!r} is not a boolean") from exc
    if math.isnan(number):
        raise ValueError(f"metrics[{key!r}] is NaN")
    return number != 0.0


def lighting_of(value: Any) -> str:
    """Normalise a lighting label to ``"Sunny"`` (day) or ``"Night"``.

    Parameters
    ----------
    value : str
        ``Sunny``/``Day`` or ``Night``, any case.

    Returns
    -------
    str
        ``"Sunny"`` or ``"Night"``.

    Raises
    ------
    ValueError
        For any other label.
    """
    text = str(value).strip().lower()
    if text in ("sunny", "day", "daylight"):
        return "Sunny"
    if text == "night":
        return "Night"
    raise ValueError(f"lighting {value!r} is neither Sunny/Day nor Night")


def grid_speed_kph(ego_speed_kph: float) -> Optional[int]:
    """The Euro NCAP grid speed an ego speed stands for, or None off the grid.

    Parameters
    ----------
    ego_speed_kph : float
        Test (VUT) speed [km/h].

    Returns
    -------
    int or None
        The multiple of 10 km/h in :data:`GRID_SPEEDS_KPH` within 0.5 km/h, else None.
    """
    nearest = int(round(ego_speed_kph / 10.0)) * 10
    if nearest in GRID_SPEEDS_KPH and abs(ego_speed_kph - nearest) <= 0.5:
        return nearest
    return None


def ncap_band(scenario_id: str, lighting: str, ego_speed_kph: float, impact_speed_kph: float) -> Optional[str]:
    """The Euro NCAP 2026 colour band of one point, computed by the rating calculator.

    Parameters
    ----------
    scenario_id : str
        ``CPNA``, ``CPFA``, ``CPNCO`` or ``CPLA``.
    lighting : str
        ``Sunny`` or ``Night`` (selects the calculator's ``"<test> day"`` / ``"<test> night"`` matrix).
    ego_speed_kph : float
        Test speed [km/h]; snapped to the grid with :func:`grid_speed_kph`.
    impact_speed_kph : float
        Relative impact speed [km/h], 0 for no contact.

    Returns
    -------
    str or None
        ``green``, ``yellow``, ``orange``, ``brown`` or ``red``; None off the grid or for another test.
    """
    from euroncap_rating_2026 import common
    from euroncap_rating_2026.crash_avoidance import matrix_processing

    speed = grid_speed_kph(ego_speed_kph)
    if speed is None or scenario_id not in PEDESTRIAN_TESTS:
        return None
    test_name = f"{scenario_id} {'day' if lighting_of(lighting) == 'Sunny' else 'night'}"
    point = matrix_processing.TestPoint(
        row=0, col=0, color=common.PredictionColor.GREEN,
        test_range=matrix_processing.TestRange.STANDARD,
        attributes={"VUT speed": f"{speed} km/h", "Function": "AEB"})
    computed = matrix_processing.ComputedTestPoint(point, test_name=test_name, value=float(impact_speed_kph))
    color = computed.measured_color
    return None if color is None else str(color.value)


def fmvss127_verdict(scenario_id: str, lighting: str, ego_speed_kph: float, impact_location_pct: float,
                     collision: bool) -> dict:
    """FMVSS No. 127 pedestrian AEB outcome: no contact wherever the standard's test conditions apply.

    Conditions applied (49 CFR 571.127, S5.2.3 and its test table; procedures S8.3 crossing path,
    S8.5 moving along the path; headlamp beam at night not distinguished here):

    * CPNA - crossing from the right, adult 5 km/h: 25 % overlap daylight, 50 % overlap daylight and
      night, subject speed 10-60 km/h.
    * CPNCO - crossing from the right behind parked vehicles, child 5 km/h: 50 %, daylight, 10-50 km/h.
    * CPFA - crossing from the left, adult running 8 km/h: 50 %, daylight and night, 10-60 km/h.
    * CPLA - moving along the path, adult 5 km/h: 25 %, daylight and night, 10-65 km/h.

    The overlap is compared with the run's Euro NCAP impact location (assumed measured from the same
    vehicle edge). Anything else is ``"not applicable"``; the stationary-pedestrian test (S8.4) has no
    Euro NCAP 2026 counterpart here.

    Parameters
    ----------
    scenario_id, lighting : str
        Test name and ``Sunny``/``Night``.
    ego_speed_kph, impact_location_pct : float
        Subject speed [km/h] and impact location [% of width].
    collision : bool
        Whether the run touched the pedestrian.

    Returns
    -------
    dict
        ``result`` (``pass``/``fail``/``not applicable``), ``rule`` and ``section``.
    """
    entry = FMVSS127_CONDITIONS.get(scenario_id)
    if entry is None:
        return {"result": "not applicable", "rule": "no FMVSS 127 scenario for this test", "section": None}
    overlaps, low, high, section = entry
    lights = overlaps.get(int(round(impact_location_pct)))
    if lights is None or abs(impact_location_pct - round(impact_location_pct)) > 0.5:
        return {"result": "not applicable", "section": section,
                "rule": f"overlap {impact_location_pct:g} % not in {sorted(overlaps)} %"}
    if lighting_of(lighting) not in lights:
        return {"result": "not applicable", "section": section,
                "rule": f"{lighting} not tested at {impact_location_pct:g} % overlap"}
    if not low <= ego_speed_kph <= high:
        return {"result": "not applicable", "section": section,
                "rule": f"speed {ego_speed_kph:g} km/h outside {low:g}-{high:g} km/h"}
    return {"result": "fail" if collision else "pass", "section": section,
            "rule": f"no contact, {low:g}-{high:g} km/h"}


def r152_max_impact_kph(ego_speed_kph: float) -> Optional[float]:
    """UN R152 M1 car-to-pedestrian limit on the relative impact speed at one subject speed.

    Parameters
    ----------
    ego_speed_kph : float
        Subject speed [km/h].

    Returns
    -------
    float or None
        The limit [km/h] (linear between the listed speeds of para 5.2.2.4), None outside 20-60 km/h.
    """
    table = R152_M1_PEDESTRIAN_MAX_IMPACT_KPH
    if not table[0][0] <= ego_speed_kph <= table[-1][0]:
        return None
    for (v0, m0), (v1, m1) in zip(table, table[1:]):
        if v0 <= ego_speed_kph <= v1:
            return m0 + (m1 - m0) * (ego_speed_kph - v0) / (v1 - v0)
    return table[-1][1]


def r152_verdict(scenario_id: str, lighting: str, ego_speed_kph: float, impact_location_pct: float,
                 impact_speed_kph: float) -> dict:
    """UN R152 (01 series, M1) car-to-pedestrian outcome.

    Applies to CPNA (pedestrian crossing from the nearside at 5 km/h) at a 50 % impact location in
    daylight with a subject speed of 20-60 km/h (para 6.6 test, para 5.2.2.4 limits): the relative
    impact speed must not exceed 0 km/h up to 40 km/h, then 10 km/h at 42, 15 at 45, 25 at 50, 30 at
    55 and 35 at 60 km/h (linear in between). Elsewhere ``"not applicable"``.

    Parameters
    ----------
    scenario_id, lighting : str
        Test name and ``Sunny``/``Night``.
    ego_speed_kph, impact_location_pct, impact_speed_kph : float
        Subject speed [km/h], impact location [% of width], relative impact speed [km/h].

    Returns
    -------
    dict
        ``result``, ``max_impact_speed_kph`` (None when not applicable), ``rule`` and ``section``.
    """
    limit = r152_max_impact_kph(ego_speed_kph)
    reasons = []
    if scenario_id != "CPNA":
        reasons.append(f"{scenario_id} is not the R152 crossing scenario")
    if abs(impact_location_pct - 50.0) > 0.5:
        reasons.append(f"impact location {impact_location_pct:g} % is not 50 %")
    if lighting_of(lighting) != "Sunny":
        reasons.append("R152 tests in daylight only")
    if limit is None:
        reasons.append(f"speed {ego_speed_kph:g} km/h outside 20-60 km/h")
    if reasons:
        return {"result": "not applicable", "max_impact_speed_kph": None, "rule": "; ".join(reasons),
                "section": R152_SECTION}
    return {"result": "pass" if impact_speed_kph <= limit + 1e-9 else "fail",
            "max_impact_speed_kph": round(limit, 3),
            "rule": f"relative impact speed <= {limit:.3g} km/h", "section": R152_SECTION}


def verdict(metrics: Mapping[str, Any]) -> dict:
    """Judge one run: impact speed, speed reduction, Euro NCAP band, FMVSS 127 and UN R152 outcomes.

    Parameters
    ----------
    metrics : mapping
        One run's flat metrics. Needs :data:`REQUIRED_KEYS`; ``speed_reduction_kph`` is used when
        present (else ego speed minus impact speed). Other keys are ignored. ``impact_speed_mps`` is
        taken as the relative impact speed the protocols grade; a run without contact counts as 0.

    Returns
    -------
    dict
        JSON-able: ``scenario_id``, ``lighting``, ``ego_speed_kph``, ``impact_location_pct``,
        ``collision``, ``impact_speed_mps``, ``impact_speed_kph``, ``speed_reduction_kph``,
        ``ncap_band`` (str or None), ``ncap_grid_speed_kph``, ``fmvss127`` and ``r152`` (dicts with
        ``result`` = ``pass``/``fail``/``not applicable``).

    Raises
    ------
    ValueError
        When a required key is missing or a value cannot be read.
    """
    missing = [key for key in REQUIRED_KEYS if key not in metrics or metrics[key] is None]
    if missing:
        raise ValueError(f"metrics lack required key(s) {missing}; need {list(REQUIRED_KEYS)}")
    scenario_id = str(metrics["scenario_id"]).strip().upper()
    lighting = lighting_of(metrics["lighting"])
    ego_speed_kph = _number(metrics, "ego_speed_kph")
    location_pct = _number(metrics, "impact_location_pct")
    collision = _bool(metrics["collision"], "collision")
    impact_mps = _number(metrics, "impact_speed_mps") if collision else 0.0
    if impact_mps < 0:
        raise ValueError(f"metrics['impact_speed_mps'] = {impact_mps} is negative")
    impact_kph = impact_mps * KPH_PER_MPS
    reduction = metrics.get("speed_reduction_kph")
    try:
        reduction_kph = float(reduction) if reduction is not None else float("nan")
    except (TypeError, ValueError):
        reduction_kph = float("nan")
    if math.isnan(reduction_kph):
        reduction_kph = ego_speed_kph - impact_kph
    return {
        "scenario_id": scenario_id,
        "lighting": lighting,
        "ego_speed_kph": ego_speed_kph,
        "impact_location_pct": location_pct,
        "collision": collision,
        "impact_speed_mps": round(impact_mps, 6),
        "impact_speed_kph": round(impact_kph, 6),
        "speed_reduction_kph": round(reduction_kph, 6),
        "ncap_grid_speed_kph": grid_speed_kph(ego_speed_kph),
        "ncap_band": ncap_band(scenario_id, lighting, ego_speed_kph, impact_kph),
        "fmvss127": fmvss127_verdict(scenario_id, lighting, ego_speed_kph, location_pct, collision),
        "r152": r152_verdict(scenario_id, lighting, ego_speed_kph, location_pct, impact_kph),
    }
