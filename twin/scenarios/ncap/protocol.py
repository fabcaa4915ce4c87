"""Which Euro NCAP protocol a scenario file follows, and where its impact location comes from.

Vector's ``OSC-NCAP-scenarios`` holds two generations of pedestrian files:

* **Euro NCAP 2026** (``OpenSCENARIO/NCAP/CA-FC_2026/``, "Crash Avoidance – Frontal Collisions" v1.1, the
  files vendored in ``assets/ncap/``): the impact location is the parameter ``ImpactLocation`` (%), and
  ``Scenario_ID`` names the test alone (``CPNA``, ``CPFA``, ``CPNCO``, ``CPLA``).
* **Euro NCAP 2023** (``OpenSCENARIO/NCAP/AEB_VRU_2023/``, "AEB/LSS VRU systems" test protocol v4.5.1): the
  impact location is the parameter ``Overlap`` (%), and ``Scenario_ID`` carries it as a suffix
  (``CPNA-25``, ``CPNA-75``, ``CPFA-50``, ``CPNCO-50``, ``CPLA-25``, ``CPLA-50``).

Both generations compute the pedestrian's geometry from that one parameter with the same expressions
(crossing: ``_Ego_impactPointOffset = Ego_width · (IL / 100) − Ego_width / 2`` on the pedestrian's trajectory;
longitudinal: ``lateral offset = Ego_width · (IL − 50) / 100``, positive to the left), so ``Overlap`` and
``ImpactLocation`` mean the same thing: the % of the car's width, 0 % on the side the pedestrian comes from
(the car's right for nearside, its left for farside, its right for the longitudinal tests).

Impact location rule (:func:`impact_location`): every source the file gives — the declared ``ImpactLocation``,
the declared ``Overlap``, the number after the last ``-`` of ``Scenario_ID`` — must agree (within 1e-6 %);
otherwise the file is refused with one line naming both values. The value is the first present of
``ImpactLocation``, ``Overlap``, ``Scenario_ID``; with none, 50 %.

Protocol rule (:func:`detect_protocol`): the first of these that decides, in this order —

1. the ``FileHeader`` ``description``: "2023" or "AEB VRU" / "AEB/LSS VRU" → 2023; "2026", "CA-FC" or
   "Crash Avoidance" → 2026 (only when the text names one of the two);
2. the ``Story`` names (``NCAP_AEB_VRU_CPNA_2023``, ``NCAP_CA-FC_CPNA_2026``), by the same markers;
3. the parameter naming: ``Overlap`` declared without ``ImpactLocation`` → 2023, ``ImpactLocation``
   without ``Overlap`` → 2026;
4. a folder of the path named ``AEB_VRU_2023`` / ``…_2023`` or ``CA-FC_2026`` / ``…_2026``;
5. a ``Scenario_ID`` with a numeric suffix (``CPNA-25``) → 2023.

Otherwise ``unknown``. A run's metrics record ``protocol`` and ``protocol_evidence`` (which rule decided).

Grading (:func:`ncap_grid`): the twin grades against the Euro NCAP 2026 grid only (the rating calculator
``euroncap-rating-2026``). The 2023 protocol scores its tests differently (per test speed, in the separate
VRU assessment protocol, which is not in the reference material here), so a 2023 run gets no Euro NCAP band
and a note saying so; sweeps leave such runs out of the calculator's score and say how many. An ``unknown``
run (and a row of an older sweep without ``protocol``) is taken as 2026 unless its ``Scenario_ID`` has a
numeric suffix, which is the 2023 naming.
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

from twin.scenarios.ncap.errors import ScenarioError

EURO_NCAP_2023 = "euro-ncap-2023"
EURO_NCAP_2026 = "euro-ncap-2026"
UNKNOWN = "unknown"

PROTOCOL_DOCUMENTS = {
    EURO_NCAP_2023: "Euro NCAP Test Protocol - AEB/LSS VRU systems v4.5.1 (implementation 2023)",
    EURO_NCAP_2026: "Euro NCAP Crash Avoidance - Frontal Collisions v1.1 (implementation 2026)",
}
"""The protocol documents Vector's files name for each generation (their ``README.md``)."""

#: The Euro NCAP grid :mod:`twin.scenarios.ncap.verdicts` grades against, per protocol (None: no grid here).
NCAP_GRIDS = {EURO_NCAP_2026: "euro-ncap-2026 (euroncap-rating-2026 calculator)", EURO_NCAP_2023: None}

NO_GRID_NOTE_2023 = ("Euro NCAP 2023 (AEB/LSS VRU v4.5.1) file: no Euro NCAP grid applies here - the twin "
                     "grades only the 2026 Frontal Collisions grid (euroncap-rating-2026); the 2023 scoring "
                     "is not implemented, so this run has no band and is left out of the calculator's score")
"""The verdict's ``ncap_note`` for a 2023-protocol run."""

IMPACT_LOCATION_PARAMETERS = ("ImpactLocation", "Overlap")
"""The impact-location parameters, 2026 naming first."""

_MARKERS = {
    EURO_NCAP_2023: (re.compile(r"(?<!\d)2023(?!\d)"), re.compile(r"AEB\s*[/_ -]?\s*(LSS\s*[/_ -]?\s*)?VRU", re.I)),
    EURO_NCAP_2026: (re.compile(r"(?<!\d)2026(?!\d)"), re.compile(r"CA-FC", re.I),
                     re.compile(r"Crash\s+Avoidance", re.I)),
}
_SUFFIX = re.compile(r"^\s*[A-Za-z][A-Za-z/_]*-(\d+(?:\.\d+)?)\s*$")


def scenario_id_location(scenario_id: Any) -> Optional[float]:
    """The impact location a 2023-style ``Scenario_ID`` names (``CPNA-25`` → 25.0, ``CPRA/Cm-50`` → 50.0),
    else None (``CPNA``, ``CPLA_FCW``, not a string)."""
    if not isinstance(scenario_id, str):
        return None
    m = _SUFFIX.match(scenario_id)
    return float(m.group(1)) if m else None


def base_test(scenario_id: Any) -> str:
    """The test a ``Scenario_ID`` names without its impact-location suffix (``CPNA-25`` → ``CPNA``), upper case."""
    text = str(scenario_id).strip().upper()
    return text.rsplit("-", 1)[0] if scenario_id_location(text) is not None else text


def impact_location(parameters: Mapping[str, Any], declared: Iterable[str], path: Path | str | None = None
                    ) -> tuple[float, str]:
    """The impact location (% of the car's width) of a resolved scenario and where it came from.

    Parameters
    ----------
    parameters : mapping
        The scenario's resolved parameter values.
    declared : iterable of str
        The names the file declares.
    path : Path, optional
        The file, for the message.

    Returns
    -------
    (float, str)
        The value and its source: ``ImpactLocation``, ``Overlap``, ``Scenario_ID`` (several joined by ``+``
        when they agree), or ``default`` (none given: 50 %).

    Raises
    ------
    ScenarioError
        When two sources disagree (one line naming both values).
    """
    declared = set(declared)
    sources = [(n, float(parameters[n])) for n in IMPACT_LOCATION_PARAMETERS if n in declared and n in parameters]
    sid = parameters.get("Scenario_ID")
    from_id = scenario_id_location(sid)
    if from_id is not None:
        sources.append(("Scenario_ID", from_id))
    if not sources:
        return 50.0, "default"
    (first, value), rest = sources[0], sources[1:]
    for name, other in rest:
        if not math.isclose(value, other, rel_tol=0.0, abs_tol=1e-6):
            shown = f"Scenario_ID = {sid!r} names {other:g} %" if name == "Scenario_ID" else f"{name} = {other:g}"
            raise ScenarioError(f"impact location: {first} = {value:g} but {shown}; give them the same value", path)
    return value, "+".join(n for n, _ in sources)


def _marked(text: Optional[str]) -> Optional[str]:
    if not text:
        return None
    hits = {p for p, pats in _MARKERS.items() if any(r.search(text) for r in pats)}
    return hits.pop() if len(hits) == 1 else None


def detect_protocol(root, path: Path | str, declared: Iterable[str],
                    scenario_id: Any = None) -> tuple[str, str]:
    """The protocol a scenario file follows and the rule that decided (see the module docstring).

    Parameters
    ----------
    root : lxml element
        The file's ``<OpenSCENARIO>`` root.
    path : Path
        The file.
    declared : iterable of str
        The parameter names it declares.
    scenario_id : str, optional
        The resolved ``Scenario_ID``.

    Returns
    -------
    (str, str)
        ``euro-ncap-2023`` / ``euro-ncap-2026`` / ``unknown``, and the evidence (e.g. ``FileHeader description``).
    """
    header = root.find("FileHeader")
    found = _marked(header.get("description") if header is not None else None)
    if found:
        return found, "FileHeader description"
    stories = " ".join(s.get("name") or "" for s in root.iterfind("Storyboard/Story"))
    found = _marked(stories)
    if found:
        return found, "Story name"
    declared = set(declared)
    if "Overlap" in declared and "ImpactLocation" not in declared:
        return EURO_NCAP_2023, "parameter Overlap"
    if "ImpactLocation" in declared and "Overlap" not in declared:
        return EURO_NCAP_2026, "parameter ImpactLocation"
    for part in reversed(Path(path).parts[:-1]):
        if re.search(r"_2023$", part):
            return EURO_NCAP_2023, f"folder {part}"
        if re.search(r"_2026$", part):
            return EURO_NCAP_2026, f"folder {part}"
    if scenario_id_location(scenario_id) is not None:
        return EURO_NCAP_2023, "Scenario_ID suffix"
    return UNKNOWN, "none"


def protocol_of(metrics: Mapping[str, Any]) -> str:
    """The protocol a run's metrics (or a sweep row) follow: ``protocol`` where it is 2023 or 2026, else the
    ``Scenario_ID`` naming (a numeric suffix: 2023; otherwise 2026, the grid graded before protocols were
    recorded)."""
    p = metrics.get("protocol")
    if p in (EURO_NCAP_2023, EURO_NCAP_2026):
        return p
    return EURO_NCAP_2023 if scenario_id_location(metrics.get("scenario_id")) is not None else EURO_NCAP_2026


def ncap_grid(protocol: str) -> tuple[Optional[str], Optional[str]]:
    """(the Euro NCAP grid a run of ``protocol`` is graded against, or None; the note when there is none)."""
    grid = NCAP_GRIDS.get(protocol)
    if grid is not None:
        return grid, None
    return None, NO_GRID_NOTE_2023 if protocol == EURO_NCAP_2023 else f"protocol {protocol!r}: no Euro NCAP grid"


def not_graded(rows: Iterable[Mapping[str, Any]]) -> dict:
    """How many runs (metrics or sweep rows) follow a protocol without a Euro NCAP grid here: {protocol: count}
    (empty when every run is on the 2026 grid's protocol)."""
    counts: dict = {}
    for row in rows:
        p = protocol_of(row)
        if NCAP_GRIDS.get(p) is None:
            counts[p] = counts.get(p, 0) + 1
    return counts


def not_graded_text(counts: Mapping[str, int]) -> str:
    """One sentence for reports: which runs were left out of the Euro NCAP score and why ('' for none)."""
    if not counts:
        return ""
    runs = ", ".join(f"{n} {p} run{'s' if n != 1 else ''}" for p, n in sorted(counts.items()))
    return (f"{runs} not graded: no Euro NCAP grid applies to that protocol here (the calculator is the 2026 "
            f"one); they are not in the score or the colour grids")
