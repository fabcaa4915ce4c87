"""Official Euro NCAP 2026 grading of a pedestrian sweep with the rating calculator ``euroncap-rating-2026``.

The calculator is driven through its own command line, each step in a child Python process run in
``workdir`` (it writes ``euroncap_rating_2026.log`` into its working directory and takes over the
root logger, so it is kept out of this process):

1. ``crash_avoidance generate-template`` writes ``ca_template.xlsx``.
2. The sweep's rows fill the ``FC - Ped & Cyc pred.`` matrices: each run's colour band
   (:func:`twin.scenarios.ncap.verdicts.verdict`) is written, as the calculator expects (``Green``,
   ``Yellow``...), into the cell of its test and lighting (``CPNA day`` ... ``CPLA night``), ego
   speed (row) and impact location (column). Several runs of one cell keep the worst band. For each
   test that was run, ``Input parameters`` gets ``Prediction - Standard``/``Extended`` = ``VTA`` and
   its column of ``FC - Ped & Cyc robust. pred.`` gets ``NO`` for every layer (no robustness claimed).
   The result is saved as ``ca_filled.xlsx``.
3. ``crash_avoidance preprocess`` picks the verification points (randomly; the child seeds Python's
   ``random`` with ``seed`` so a grading is reproducible) and writes ``pre/ca_preprocessed_template.xlsx``.
4. The ``Value`` of every picked point of our tests in ``FC - Ped & Cyc verif.`` is set to the worst
   run's relative impact speed [km/h] of that cell (our simulation is both the prediction and the
   verification test), saved as ``ca_measured.xlsx``.
5. ``crash_avoidance compute-score`` scores it into ``out/ca_<time>_report.xlsx``, whose ``Test Scores``,
   ``Category Scores`` and ``Scenario Scores`` sheets are read back.

Tests and cells the sweep did not run stay as the template leaves them: blank cells are read as
Grey (not predicted: never picked for verification, worth nothing), and a test whose prediction
method is blank is "not claimed" by the calculator and scores 0 in all three layers
(``matrix_processing.get_prediction_methods``). The Frontal Collisions general-requirement rule
(``compute_score.check_general_requirements_rules``) zeroes all Frontal Collisions points when the
CPNA day or night cell it checks is coloured but not Green; an uncoloured cell does not trip it.
Only the CPLA AEB rows are filled (the CPLA rows with a blank Function, the FCW-or-AEB choice band,
stay blank: the twin has no FCW-TTC result).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

from twin.scenarios.ncap.protocol import not_graded
from twin.scenarios.ncap.verdicts import PEDESTRIAN_TESTS, verdict

PREDICTION_SHEET = "FC - Ped & Cyc pred."
ROBUSTNESS_SHEET = "FC - Ped & Cyc robust. pred."
VERIFICATION_SHEET = "FC - Ped & Cyc verif."
PREDICTION_METHOD = "VTA"

#: Colour severity, worst last (the calculator's order, ``test_info.compute_loadcase_score``).
BAND_RANK = {"green": 0, "yellow": 1, "orange": 2, "brown": 3, "red": 4}

_DRIVER = (
    "import random, sys\n"
    "random.seed(int(sys.argv[1]))\n"
    "from euroncap_rating_2026.cli import cli\n"
    "cli(sys.argv[2:], prog_name='euroncap_rating_2026')\n"
)


class GradingError(RuntimeError):
    """The calculator refused or failed a step; the message carries its output."""


def _run_calculator(args: list, workdir: Path, seed: int) -> str:
    env = dict(os.environ)
    env.setdefault("MPLBACKEND", "Agg")
    proc = subprocess.run([sys.executable, "-c", _DRIVER, str(seed), *args], cwd=workdir, env=env,
                          capture_output=True, text=True, timeout=600)
    output = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise GradingError(f"euroncap_rating_2026 {' '.join(args)} failed ({proc.returncode}):\n{output[-4000:]}")
    return output


def _cell_key(v: Mapping[str, Any]) -> tuple:
    lighting = "day" if v["lighting"] == "Sunny" else "night"
    return (f"{v['scenario_id']} {lighting}", v["ncap_grid_speed_kph"], int(round(v["impact_location_pct"])))


def _worst_by_cell(results_rows: Iterable[Mapping[str, Any]]) -> dict:
    cells: dict = {}
    for row in results_rows:
        v = verdict(row)
        if v["scenario_id"] not in PEDESTRIAN_TESTS or v["ncap_band"] is None:
            continue
        key = _cell_key(v)
        old = cells.get(key)
        if old is None or (BAND_RANK[v["ncap_band"]], v["impact_speed_kph"]) > (
                BAND_RANK[old["ncap_band"]], old["impact_speed_kph"]):
            cells[key] = v
    return cells


def _blocks(ws) -> dict:
    """Title -> (header row, first data row, last data row) of each matrix in a prediction sheet."""
    blocks = {}
    row = 1
    while row <= ws.max_row:
        title = ws.cell(row, 1).value
        if isinstance(title, str) and ws.cell(row, 5).value == "Impact location":
            header = row + 1
            last = header
            while ws.cell(last + 1, 1).value not in (None, ""):
                last += 1
            blocks[title.strip()] = (header, header + 1, last)
            row = last + 1
        else:
            row += 1
    return blocks


def _fill_predictions(wb, cells: dict) -> list:
    from euroncap_rating_2026.crash_avoidance import data_model

    ws = wb[PREDICTION_SHEET]
    blocks = _blocks(ws)
    placed = []
    for (test_name, speed, location), v in sorted(cells.items()):
        if test_name not in blocks:
            continue
        header, first, last = blocks[test_name]
        index = data_model.MATRIX_INDICES[test_name]
        columns = range(index["start_col"] + 1, index["start_col"] + index["n_cols"] + 1)  # 1-based
        column = next((c for c in columns if ws.cell(header, c).value is not None
                       and abs(float(ws.cell(header, c).value) * 100.0 - location) < 0.5), None)
        if column is None:
            continue
        function_column = 3 if test_name.startswith("CPLA") else None
        for r in range(first, last + 1):
            if ws.cell(r, 1).value != f"{speed} km/h":
                continue
            if function_column is not None and ws.cell(r, function_column).value != "AEB":
                continue
            ws.cell(r, column).value = v["ncap_band"].capitalize()
            placed.append((test_name, speed, location))
            break
    return placed


def _claim_tests(wb, tests: set) -> None:
    ip = wb["Input parameters"]
    current = None
    for r in range(2, ip.max_row + 1):
        if ip.cell(r, 5).value not in (None, ""):
            current = str(ip.cell(r, 5).value).strip()
        if current in tests and str(ip.cell(r, 6).value).startswith("Prediction - "):
            ip.cell(r, 7).value = PREDICTION_METHOD
    rb = wb[ROBUSTNESS_SHEET]
    for c in range(3, rb.max_column + 1):
        if rb.cell(1, c).value in tests:
            for r in range(2, rb.max_row + 1):
                if rb.cell(r, 2).value not in (None, ""):
                    rb.cell(r, c).value = "NO"


def _fill_verification(wb, cells: dict) -> int:
    ws = wb[VERIFICATION_SHEET]
    header_row = next(r for r in range(2, ws.max_row + 1)
                      if ws.cell(r, 1).value == "Scenario" and ws.cell(r, 2).value not in (None, ""))
    names = {ws.cell(header_row, c).value: c for c in range(1, ws.max_column + 1)}
    filled = 0
    for r in range(header_row + 1, ws.max_row + 1):
        test_name = ws.cell(r, names["Scenario"]).value
        if not test_name:
            continue
        speed_text = str(ws.cell(r, names["VUT speed"]).value or "")
        location_text = str(ws.cell(r, names["Impact location"]).value or "").rstrip("%")
        try:
            key = (str(test_name).strip(), int(float(speed_text.replace("km/h", ""))), int(round(float(location_text))))
        except ValueError:
            continue
        v = cells.get(key)
        if v is not None:
            ws.cell(r, names["Value"]).value = round(v["impact_speed_kph"], 3)
            filled += 1
    return filled


def _read_sheet(wb, name: str, key_columns: tuple) -> list:
    ws = wb[name]
    header = [c.value for c in ws[1]]
    rows, last = [], {}
    for values in ws.iter_rows(min_row=2, values_only=True):
        record = dict(zip(header, values))
        for k in key_columns:  # merged-looking columns: carry the last non-blank value down
            if record.get(k) in (None, ""):
                record[k] = last.get(k)
            else:
                last[k] = record[k]
        rows.append(record)
    return rows


def _score(value: Any) -> Optional[float]:
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def grade(results_rows: list, workdir: Path, seed: int = 0) -> dict:
    """Fill the Euro NCAP 2026 crash-avoidance workbook from a sweep and score it with the calculator.

    Parameters
    ----------
    results_rows : list of dict
        The sweep's rows (``results.csv`` records; see :func:`twin.scenarios.ncap.verdicts.verdict`
        for the keys used). Rows of other tests or off the Euro NCAP grid are skipped.
    workdir : Path
        Folder for the workbooks and the calculator's log; created if missing.
    seed : int
        Seed for the calculator's random choice of verification points.

    Returns
    -------
    dict
        JSON-able: ``calculator_version``; ``filled_workbook`` (the template with our predictions),
        ``scored_workbook`` (the calculator's report); ``cells_filled`` and ``verification_points``
        (counts); ``tests_claimed``; ``pedestrian_cyclist_score`` and ``_max`` (the Frontal
        Collisions - Pedestrian & cyclist stage score); ``test_scores`` (stage element/subelement
        rows), ``category_scores`` and ``scenario_scores`` (``{scenario: {layer: [score, max]}}``
        for our tests); ``not_graded`` (``{protocol: runs}`` left out: a protocol without a Euro NCAP grid
        here, e.g. the 2023 files, :mod:`twin.scenarios.ncap.protocol`).

    Raises
    ------
    GradingError
        When a calculator step fails.
    ValueError
        When a row lacks a required metric.
    """
    import openpyxl
    from importlib.metadata import version

    calculator_version = version("euroncap-rating-2026")

    workdir = Path(workdir).resolve()
    workdir.mkdir(parents=True, exist_ok=True)
    cells = _worst_by_cell(results_rows)
    tests = {key[0].split()[0] for key in cells}

    _run_calculator(["crash_avoidance", "generate-template"], workdir, seed)
    wb = openpyxl.load_workbook(workdir / "ca_template.xlsx")
    placed = _fill_predictions(wb, cells)
    _claim_tests(wb, tests)
    filled = workdir / "ca_filled.xlsx"
    wb.save(filled)

    pre = workdir / "pre"
    pre.mkdir(exist_ok=True)
    _run_calculator(["crash_avoidance", "preprocess", "-i", str(filled), "-o", str(pre)], workdir, seed)
    wb = openpyxl.load_workbook(pre / "ca_preprocessed_template.xlsx")
    n_verified = _fill_verification(wb, cells)
    measured = workdir / "ca_measured.xlsx"
    wb.save(measured)

    out = workdir / "out"
    out.mkdir(exist_ok=True)
    for old in out.glob("ca_*_report.xlsx"):
        old.unlink()
    _run_calculator(["crash_avoidance", "compute-score", "-i", str(measured), "-o", str(out)], workdir, seed)
    reports = sorted(out.glob("ca_*_report.xlsx"))
    if not reports:
        raise GradingError(f"compute-score wrote no report into {out}")
    wb = openpyxl.load_workbook(reports[-1], data_only=True)

    test_scores = [{"stage_element": r.get("Stage element"), "stage_subelement": r.get("Stage subelement"),
                    "score": _score(r.get("Score")), "max": _score(r.get("Max score"))}
                   for r in _read_sheet(wb, "Test Scores", ("Stage element",)) if r.get("Stage subelement")]
    category_scores = [{"stage_element": r.get("Stage element"), "stage_subelement": r.get("Stage subelement"),
                        "category": r.get("Category"), "score": _score(r.get("Score")),
                        "max": _score(r.get("Max score"))}
                       for r in _read_sheet(wb, "Category Scores", ("Stage element", "Stage subelement"))
                       if r.get("Category")]
    scenario_scores: dict = {}
    for r in _read_sheet(wb, "Scenario Scores", ("Stage element", "Stage subelement", "Category", "Scenario")):
        if r.get("Scenario") in PEDESTRIAN_TESTS and r.get("Layer"):
            scenario_scores.setdefault(r["Scenario"], {})[r["Layer"]] = [_score(r.get("Score")),
                                                                       _score(r.get("Max score"))]
    ped = next((t for t in test_scores if t["stage_element"] == "Frontal Collisions"
                and t["stage_subelement"] == "Pedestrian & cyclist"), None)
    return {
        "calculator": "euroncap-rating-2026",
        "calculator_version": str(calculator_version),
        "filled_workbook": str(filled),
        "scored_workbook": str(reports[-1]),
        "seed": seed,
        "cells_filled": len(placed),
        "verification_points": n_verified,
        "tests_claimed": sorted(tests),
        "pedestrian_cyclist_score": None if ped is None else ped["score"],
        "pedestrian_cyclist_max": None if ped is None else ped["max"],
        "test_scores": test_scores,
        "category_scores": category_scores,
        "scenario_scores": scenario_scores,
        "not_graded": not_graded(results_rows),
    }
