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

FMVSS No. 127 and UN R152
-------------------------
The comments above :data:`FMVSS127_CONDITIONS` and :data:`R152_M1_PEDESTRIAN_MAX_IMPACT_KPH` give, for every
number and condition applied, the document and paragraph or table it was checked against, and say which
points remain provisional and why.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional

from twin.scenarios.ncap.protocol import base_test, ncap_grid, protocol_of

KPH_PER_MPS = 3.6

#: Keys :func:`verdict` needs in a run's metrics.
REQUIRED_KEYS = ("scenario_id", "ego_speed_kph", "impact_location_pct", "lighting", "collision",
                 "impact_speed_mps")

#: Pedestrian tests the verdicts cover (Euro NCAP 2026 names).
PEDESTRIAN_TESTS = ("CPNA", "CPFA", "CPNCO", "CPLA")

#: Euro NCAP grid speeds the calculator has a band table for (CPLA runs up to 80 km/h).
GRID_SPEEDS_KPH = (10, 20, 30, 40, 50, 60, 70, 80)

# FMVSS No. 127 (49 CFR 571.127, final rule 89 FR 39686, 9 May 2024; regulatory text at 89 FR 39779), pedestrian
# AEB. Checked against the codified text of 571.127 as published on 9 May 2024:
# * S5.2.3: the vehicle must give a forward collision warning and brake automatically "such that" it does not
#   collide with the pedestrian test mannequin, tested per S8 under the conditions of S6 -> pass = no contact.
#   (The FCW half is not judged here: the twin has no warning output.) S5.2.1 / S5.2.2: FCW and AEB must work
#   at any speed above 10 and below 73 km/h.
# * The test conditions are table 2 to S8.1.1 (direction, overlap, obstruction, subject speed "any" in a range,
#   pedestrian speed, lighting), with the procedures S8.3.1 (crossing from the right, adult), S8.3.2 (from the
#   left, adult), S8.3.3 (from the right behind two parked vehicle test devices, child), S8.4 (stationary
#   adult, 25 % right, facing away) and S8.5 (adult walking along the path, 25 % right).
# * S8.1.2: overlap = share of the vehicle's width the mannequin traverses, measured from the side the mannequin
#   starts on; the actual overlap is within 0.15 m of the specified one.
# * S6.1.3: daylight = ambient illumination >= 2000 lux; darkness = <= 0.2 lux. S6.3.12(b): darkness tests run
#   with the lower beams and separately with the upper beams. The twin models no headlamps, so one "Night" run
#   stands for both beams.
# Rows a Euro NCAP test maps onto: (overlaps [% of width] -> lightings, lowest and highest subject speed
# [km/h], inclusive ("any speed between"), section).
# CPNA  = S8.3.1, adult from the right at 5 km/h: 25 % daylight only (S8.3.1(b)), 50 % daylight and darkness.
# CPFA  = S8.3.2, adult from the left at 8 km/h, 50 %: daylight only (S8.3.2(b)).
# CPNCO = S8.3.3, child from the right at 5 km/h, obstructed, 50 %, 10-50 km/h, daylight only.
# CPLA  = S8.5, adult along the path at 5 km/h, 25 %, 10-65 km/h, daylight and darkness.
# The obstructed row is the May 2024 text: a correction to "the test scenario for obstructed pedestrian
# crossing the road" published 26 Nov 2024 (89 FR 93199) was not read here.
FMVSS127_CONDITIONS = {
    "CPNA": ({25: ("Sunny",), 50: ("Sunny", "Night")}, 10.0, 60.0,
             "S5.2.3; table 2 to S8.1.1; S8.3.1 crossing from the right (adult, 5 km/h)"),
    "CPNCO": ({50: ("Sunny",)}, 10.0, 50.0,
              "S5.2.3; table 2 to S8.1.1; S8.3.3 crossing from the right, obstructed (child, 5 km/h)"),
    "CPFA": ({50: ("Sunny",)}, 10.0, 60.0,
             "S5.2.3; table 2 to S8.1.1; S8.3.2 crossing from the left (adult running, 8 km/h)"),
    "CPLA": ({25: ("Sunny", "Night")}, 10.0, 65.0,
             "S5.2.3; table 2 to S8.1.1; S8.5 moving along the path (adult, 5 km/h)"),
}

#: FMVSS No. 127 S8.4 (stationary adult at 25 % right overlap, 10-55 km/h, daylight and darkness): no Euro NCAP
#: 2026 test of the twin maps onto it; kept for reference in the same shape as :data:`FMVSS127_CONDITIONS`.
FMVSS127_STATIONARY = ({25: ("Sunny", "Night")}, 10.0, 55.0,
                       "S5.2.3; table 2 to S8.1.1; S8.4 stationary pedestrian (adult)")

#: FMVSS No. 127 S5.2.1 / S5.2.2: pedestrian FCW and AEB operate above 10 and below 73 km/h.
FMVSS127_PEDESTRIAN_OPERATING_RANGE_KPH = (10.0, 73.0)

# UN R152 (AEBS for M1 and N1), car-to-pedestrian scenario, M1 vehicles. Read from copies of the official texts
# (tables as printed):
# * 01 series onwards (table unchanged in the 02 series consolidation E/ECE/TRANS/505/Rev.3/Add.151/Rev.2,
#   15 June 2023, para 5.2.2.4 table for M1): maximum impact speed 0 km/h from 20 to 40 km/h; at 42 km/h 10 km/h
#   at maximum mass but 0 km/h at mass in running order; 15 at 45, 25 at 50, 30 at 55, 35 at 60 km/h (both
#   masses). These are the M1 car-to-car values, as GRVA-04-10 (CLEPA/OICA, 20 Sep 2019) said the 01 series
#   (ECE/TRANS/WP.29/GRVA/2019/16, adopted as ECE/TRANS/WP.29/2020/10) intended; phased in from May 2024.
# * Original series (E/ECE/TRANS/505/Rev.3/Add.151, authentic text ECE/TRANS/WP.29/2019/61, para 5.2.2.4):
#   0 km/h from 20 to 30 km/h, then 20 at 35, 25 at 40, 30 at 45, 35 at 50, 40 at 55, 45 at 60 km/h (both
#   masses): a speed reduction of at least 15 km/h from 35 km/h up.
# * Para 5.2.2.3: active at least from 20 to 60 km/h. Para 6.6 (as amended by Supplement 3 to the original
#   series, ECE/TRANS/WP.29/2021/15): pedestrian target crossing perpendicular to the path at 5 km/h; M1 test
#   speeds 20 (+2/-0), 30 (+0/-2) and 60 (+0/-2) km/h. Test conditions (para 6): ambient illumination at least 2000 lux
#   for the pedestrian tests (1000 lux is the car-to-car value).
# * Between listed speeds the limit of the next higher listed speed applies: the footnote to the car-to-car
#   table of para 5.2.1.4 says so (e.g. 53 km/h -> the 55 km/h value); its twin under the pedestrian table was
#   not read, so applying it there is PROVISIONAL (it was linear interpolation before, which is not in R152).
# * PROVISIONAL as well: the impact point at 50 % of the width (the vehicle's centre line) comes from a
#   June 2019 presentation of the draft regulation (slideplayer.com/17433410), not from the adopted para 6.6;
#   and whether R152's target is an adult or a child dummy, and from which side it crosses, was not read - the
#   twin maps R152 onto CPNA (adult from the nearside at 5 km/h, 50 %, daylight).
#: 01 series M1 pedestrian limits at mass in running order (the column applied by default): (subject speed,
#: maximum impact speed) [km/h].
R152_M1_PEDESTRIAN_MAX_IMPACT_KPH = (
    (20.0, 0.0), (25.0, 0.0), (30.0, 0.0), (35.0, 0.0), (40.0, 0.0),
    (42.0, 0.0), (45.0, 15.0), (50.0, 25.0), (55.0, 30.0), (60.0, 35.0),
)
#: 01 series M1 pedestrian limits at maximum mass.
R152_M1_PEDESTRIAN_MAX_IMPACT_MAX_MASS_KPH = (
    (20.0, 0.0), (25.0, 0.0), (30.0, 0.0), (35.0, 0.0), (40.0, 0.0),
    (42.0, 10.0), (45.0, 15.0), (50.0, 25.0), (55.0, 30.0), (60.0, 35.0),
)
#: Original-series M1 pedestrian limits (the same at both masses).
R152_ORIGINAL_M1_PEDESTRIAN_MAX_IMPACT_KPH = (
    (20.0, 0.0), (25.0, 0.0), (30.0, 0.0), (35.0, 20.0), (40.0, 25.0),
    (45.0, 30.0), (50.0, 35.0), (55.0, 40.0), (60.0, 45.0),
)
R152_MASS_CONDITIONS = {"running_order": "mass in running order", "max_mass": "maximum mass"}
R152_SECTION = ("UN R152 01 series (unchanged in 02 series) para 5.2.2.4 (M1), test para 6.6: pedestrian crossing "
                "at 5 km/h, 50 % impact point, daylight")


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

    Conditions applied (49 CFR 571.127 as of 9 May 2024: S5.2.3, table 2 to S8.1.1, S8.3.1-S8.3.3, S8.5;
    speed ranges inclusive; one "Night" run stands for both headlamp beams, S6.3.12(b)):

    * CPNA - crossing from the right, adult 5 km/h (S8.3.1): 25 % overlap in daylight only, 50 % overlap in
      daylight and darkness, subject speed 10-60 km/h.
    * CPNCO - crossing from the right behind two parked vehicles, child 5 km/h (S8.3.3): 50 %, daylight,
      10-50 km/h.
    * CPFA - crossing from the left, adult running 8 km/h (S8.3.2): 50 %, daylight only, 10-60 km/h.
    * CPLA - moving along the path, adult 5 km/h (S8.5): 25 %, daylight and darkness, 10-65 km/h.

    The overlap (S8.1.2: measured from the side the mannequin starts on) is compared with the run's Euro NCAP
    impact location within 0.5 percentage points. Anything else is ``"not applicable"``; the stationary
    pedestrian test (S8.4, :data:`FMVSS127_STATIONARY`) has no Euro NCAP 2026 counterpart here. The forward
    collision warning S5.2.3 also requires is not judged (the twin has no warning output).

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
        ``result`` (``pass``/``fail``/``not applicable``), ``rule`` and ``section``; when applicable also
        ``lighting_condition`` (``daylight`` or ``darkness, lower and upper beams``) and ``note``.
    """
    entry = FMVSS127_CONDITIONS.get(scenario_id)
    if entry is None:
        return {"result": "not applicable", "rule": "no FMVSS 127 scenario for this test", "section": None}
    overlaps, low, high, section = entry
    lights = overlaps.get(int(round(impact_location_pct)))
    if lights is None or abs(impact_location_pct - round(impact_location_pct)) > 0.5:
        return {"result": "not applicable", "section": section,
                "rule": f"overlap {impact_location_pct:g} % not in {sorted(overlaps)} %"}
    light = lighting_of(lighting)
    if light not in lights:
        return {"result": "not applicable", "section": section,
                "rule": f"{light} not tested at {impact_location_pct:g} % overlap"}
    if not low - 1e-9 <= ego_speed_kph <= high + 1e-9:
        return {"result": "not applicable", "section": section,
                "rule": f"speed {ego_speed_kph:g} km/h outside {low:g}-{high:g} km/h"}
    return {"result": "fail" if collision else "pass", "section": section,
            "rule": f"no contact, {low:g}-{high:g} km/h",
            "lighting_condition": "daylight" if light == "Sunny" else "darkness, lower and upper beams",
            "note": "S5.2.3 also requires a forward collision warning; not assessed"}


def _r152_table(mass: str, series: str):
    if series == "00":
        return R152_ORIGINAL_M1_PEDESTRIAN_MAX_IMPACT_KPH
    if series != "01":
        raise ValueError(f"R152 series {series!r} is neither '00' (original) nor '01'")
    if mass == "running_order":
        return R152_M1_PEDESTRIAN_MAX_IMPACT_KPH
    if mass == "max_mass":
        return R152_M1_PEDESTRIAN_MAX_IMPACT_MAX_MASS_KPH
    raise ValueError(f"R152 mass condition {mass!r} is not one of {sorted(R152_MASS_CONDITIONS)}")


def r152_max_impact_kph(ego_speed_kph: float, mass: str = "running_order", series: str = "01") -> Optional[float]:
    """UN R152 M1 car-to-pedestrian limit on the impact speed at one subject speed.

    Parameters
    ----------
    ego_speed_kph : float
        Subject speed [km/h].
    mass : str
        ``"running_order"`` (mass in running order, default) or ``"max_mass"`` (maximum mass); the two
        01-series columns differ only at 42 km/h (0 and 10 km/h).
    series : str
        ``"01"`` (01 series and later, default) or ``"00"`` (original series).

    Returns
    -------
    float or None
        The limit [km/h] of para 5.2.2.4: between listed speeds the limit of the next higher listed speed
        (provisional for this table, see the module notes); None outside 20-60 km/h.

    Raises
    ------
    ValueError
        For an unknown mass condition or series.
    """
    table = _r152_table(mass, series)
    if not table[0][0] - 1e-9 <= ego_speed_kph <= table[-1][0] + 1e-9:
        return None
    for speed, limit in table:
        if ego_speed_kph <= speed + 1e-9:
            return limit
    return table[-1][1]


def r152_verdict(scenario_id: str, lighting: str, ego_speed_kph: float, impact_location_pct: float,
                 impact_speed_kph: float, mass: str = "running_order") -> dict:
    """UN R152 (01 series, M1) car-to-pedestrian outcome.

    Applies to CPNA (pedestrian crossing from the nearside at 5 km/h) at a 50 % impact location in
    daylight with a subject speed of 20-60 km/h (para 6.6 test, para 5.2.2.4 limits). 01 series, mass in
    running order by default: the impact speed must not exceed 0 km/h up to 42 km/h, then 15 km/h at 45, 25 at
    50, 30 at 55 and 35 at 60 km/h (at maximum mass 10 km/h at 42 km/h); between listed speeds the next higher
    listed speed's limit applies. The original series' limits (0 km/h up to 30 km/h, then 20 at 35 rising by
    5 km/h per 5 km/h to 45 at 60 km/h) are reported beside it. Elsewhere ``"not applicable"``.

    Parameters
    ----------
    scenario_id, lighting : str
        Test name and ``Sunny``/``Night``.
    ego_speed_kph, impact_location_pct, impact_speed_kph : float
        Subject speed [km/h], impact location [% of width], relative impact speed [km/h].
    mass : str
        ``"running_order"`` (default) or ``"max_mass"``: which 01-series column is applied.

    Returns
    -------
    dict
        ``result``, ``max_impact_speed_kph`` (the applied 01-series limit; None when not applicable),
        ``rule``, ``section``, ``mass_condition``, ``max_impact_speed_max_mass_kph``,
        ``original_series_result`` and ``original_series_max_impact_speed_kph`` (None when not applicable).
    """
    limit = r152_max_impact_kph(ego_speed_kph, mass=mass)
    reasons = []
    if scenario_id != "CPNA":
        reasons.append(f"{scenario_id} is not the R152 crossing scenario")
    if abs(impact_location_pct - 50.0) > 0.5:
        reasons.append(f"impact location {impact_location_pct:g} % is not 50 %")
    if lighting_of(lighting) != "Sunny":
        reasons.append("R152 tests in daylight only (at least 2000 lux)")
    if limit is None:
        reasons.append(f"speed {ego_speed_kph:g} km/h outside 20-60 km/h")
    common = {"section": R152_SECTION, "mass_condition": R152_MASS_CONDITIONS[mass]}
    if reasons:
        return {"result": "not applicable", "max_impact_speed_kph": None, "rule": "; ".join(reasons), **common,
                "max_impact_speed_max_mass_kph": None, "original_series_result": "not applicable",
                "original_series_max_impact_speed_kph": None}
    max_mass_limit = r152_max_impact_kph(ego_speed_kph, mass="max_mass")
    original = r152_max_impact_kph(ego_speed_kph, series="00")
    return {"result": "pass" if impact_speed_kph <= limit + 1e-9 else "fail",
            "max_impact_speed_kph": round(limit, 3),
            "rule": f"impact speed <= {limit:g} km/h ({R152_MASS_CONDITIONS[mass]})", **common,
            "max_impact_speed_max_mass_kph": round(max_mass_limit, 3),
            "original_series_result": "pass" if impact_speed_kph <= original + 1e-9 else "fail",
            "original_series_max_impact_speed_kph": round(original, 3)}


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
        ``result`` = ``pass``/``fail``/``not applicable``); ``protocol`` (the run's ``protocol``, else from the
        ``Scenario_ID`` naming: :func:`twin.scenarios.ncap.protocol.protocol_of`), ``test`` (the Scenario_ID
        without an impact-location suffix, judged by FMVSS 127 and UN R152), ``ncap_grid`` (the Euro NCAP grid
        graded against; None for a 2023-protocol run, whose ``ncap_band`` is then None) and ``ncap_note``
        (why there is no grid; None with one); ``false_activation`` (``flagged``, ``time_s``,
        ``cause``, ``causes``, ``detail``), ``pedestrian_visible_from_s`` and ``vru``
        (:func:`twin.scenarios.false_activation.false_activation_verdict`).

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
    # the protocol decides the Euro NCAP grid (twin/scenarios/ncap/protocol.py): a 2023 file (Overlap,
    # Scenario_ID "CPNA-25") gets no band and a note; FMVSS 127 / UN R152 judge its test ("CPNA") as any other
    protocol = protocol_of(metrics)
    grid, note = ncap_grid(protocol)
    test = base_test(scenario_id)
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
        "ncap_band": ncap_band(scenario_id, lighting, ego_speed_kph, impact_kph) if grid is not None else None,
        "fmvss127": fmvss127_verdict(test, lighting, ego_speed_kph, location_pct, collision),
        "r152": r152_verdict(test, lighting, ego_speed_kph, location_pct, impact_kph),
        "protocol": protocol,
        "test": test,
        "ncap_grid": grid,
        "ncap_note": note,
        **_false_activation(metrics),
    }


def _false_activation(metrics: Mapping[str, Any]) -> dict:
    """``false_activation``, ``pedestrian_visible_from_s`` and ``vru`` (:mod:`twin.scenarios.false_activation`)."""
    from twin.scenarios.false_activation import false_activation_verdict
    return false_activation_verdict(metrics)
