"""Run a braking scenario and write its artefact set into an output folder, atomically."""
from __future__ import annotations

from pathlib import Path

from twin import __version__
from twin.artifacts import atomic_output_dir, write_csv, write_json
from twin.metrics import brake_metrics
from twin.scenarios.braking import TRACE_COLUMNS, BrakeScenario, run_brake


def run_and_write(cfg: BrakeScenario, out: Path, plots: bool = True) -> dict:
    """Run ``cfg``; write ``metrics.json``, ``trace.csv`` and (optionally) PNG plots to ``out``."""
    run = run_brake(cfg)
    metrics = brake_metrics(run)
    with atomic_output_dir(Path(out)) as tmp:
        write_csv(tmp / "trace.csv", TRACE_COLUMNS, run.trace)
        if plots:
            from twin.plots import write_brake_plots
            write_brake_plots(run, tmp)
        write_json(tmp / "metrics.json", {**metrics, "config": cfg.model_dump(), "twin_version": __version__,
                                          "vehicle_mass_kg": run.mass_kg})
    return metrics
