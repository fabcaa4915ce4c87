"""Plots of a braking run in the layout of the paper's braking-comparison figure:
distance to the pedestrian, speed and brake command against time."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _distance(ax, run) -> None:
    t = run.column("time_s")
    ax.plot(t, run.column("gap_m"), label="true distance")
    measured = run.column("measured_gap_m")
    if run.config.perception != "truth":
        ax.plot(t, measured, ".", ms=2, alpha=0.6, label="measured distance")
    ax.axhline(run.config.stop_distance_m, color="k", ls="--", lw=0.8, label="stop distance")
    ax.set_ylabel("distance to pedestrian (m)")
    ax.legend(loc="upper right", fontsize=8)


def _speed(ax, run) -> None:
    t = run.column("time_s")
    ax.plot(t, run.column("speed_mps"), label="speed")
    ax.plot(t, np.clip(run.column("reference_speed_mps"), 0, None), lw=0.8, label="reference speed (≥ 0)")
    ax.set_ylim(bottom=-0.2, top=max(1.0, 1.3 * float(np.nanmax(run.column("speed_mps")))))
    ax.set_ylabel("speed (m/s)")
    ax.legend(loc="upper right", fontsize=8)


def _brake(ax, run) -> None:
    t = run.column("time_s")
    ax.plot(t, run.column("brake_torque_cmd_nm"), label="commanded torque")
    ax.plot(t, run.column("brake_torque_nm"), label="actual torque")
    ax.set_ylabel("brake torque (N·m)")
    pedal = run.column("brake_pedal")
    if np.nanmax(pedal) > 0:
        ax2 = ax.twinx()
        ax2.plot(t, pedal, color="tab:green", lw=0.8, label="brake pedal command")
        ax2.set_ylabel("brake pedal (fraction)")
        ax2.set_ylim(0.0, 0.5)
        ax2.legend(loc="center right", fontsize=8)
    ax.legend(loc="upper right", fontsize=8)


PANELS = {"distance": _distance, "speed": _speed, "brake": _brake}


def write_brake_plots(run, out_dir: Path) -> list[Path]:
    """``summary.png`` (three panels) plus one PNG per panel; returns the paths written."""
    out_dir = Path(out_dir)
    written = []
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for ax, (name, draw) in zip(axes, PANELS.items()):
        draw(ax, run)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    cfg = run.config
    fig.suptitle(f"braking run: {cfg.speed_mps:.2f} m/s, pedestrian at {cfg.pedestrian_distance_m:.1f} m, "
                 f"stop {cfg.stop_distance_m:.1f} m, perception {cfg.perception}, seed {cfg.seed}")
    fig.tight_layout()
    path = out_dir / "summary.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)
    for name, draw in PANELS.items():
        fig, ax = plt.subplots(figsize=(6, 4))
        draw(ax, run)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
