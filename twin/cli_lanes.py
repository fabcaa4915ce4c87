"""``twin`` lane-perception commands: eval-lanes."""
from __future__ import annotations

from pathlib import Path

import click

from twin.cli_types import Bounded


def register(main: click.Group, bench_group: click.Group) -> None:
    """Add these commands to the ``twin`` group and its ``bench`` subgroup."""

    @main.command("eval-lanes")
    @click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
                  help="Folder to write results.json, frames.csv and sample PNGs into (replaced).")
    @click.option("--roads", default="straight,r300,r150", show_default=True,
                  help="Comma-separated roads: straight, r300, r150.")
    @click.option("--lighting", "lightings", default="day,dusk", show_default=True,
                  help="Comma-separated lighting presets.")
    @click.option("--sequence-s", type=Bounded(0, 60, "s"), default=4.0, show_default=True,
                  help="Driven (weaving) sequence per road and lighting, scored raw and filtered; 0: none.")
    @click.option("--seed", type=Bounded(0, 2**32 - 1, integer=True), default=0, show_default=True,
                  help="Seed of the sensor noise and the road texture.")
    @click.option("--quick", is_flag=True, help="One station and three offsets per road (a smoke run).")
    def eval_lanes_cmd(out, roads, lightings, sequence_s, seed, quick) -> None:
        """Lane-detection accuracy on rendered frames: offset and heading errors against the truth."""
        from twin.scenarios.lane_eval import LaneEvalConfig, evaluate_lanes
        extra = {"stations_m": (21.0,), "offsets_m": (-0.5, 0.0, 0.5), "headings_deg": (-2.0, 2.0)} if quick else {}
        try:
            cfg = LaneEvalConfig(roads=tuple(r.strip() for r in roads.split(",") if r.strip()),
                                 lightings=tuple(s.strip() for s in lightings.split(",") if s.strip()),
                                 sequence_s=sequence_s, seed=seed, **extra)
        except ValueError as err:
            raise click.UsageError(str(err)) from None
        res = evaluate_lanes(cfg, out, progress=True)
        a = res["all"]
        g = a["grid"]
        click.echo(f"grid: {g['frames']} frames, detection rate {g['detection_rate']:.3f}, offset error RMS "
                   f"{g['raw_offset_error_m']['rms']:.3f} m max {g['raw_offset_error_m']['max_abs']:.3f} m, "
                   f"heading error RMS {g['raw_heading_error_rad']['rms']:.4f} rad, "
                   f"detector {g['median_detect_ms']:.1f} ms/frame")
        if "sequence" in a:
            s = a["sequence"]
            click.echo(f"sequence: {s['frames']} frames, offset error RMS raw {s['raw_offset_error_m']['rms']:.3f} m, "
                       f"filtered {s['filtered_offset_error_m']['rms']:.3f} m; heading RMS raw "
                       f"{s['raw_heading_error_rad']['rms']:.4f} rad, filtered "
                       f"{s['filtered_heading_error_rad']['rms']:.4f} rad")
        click.echo(f"target (offset error <= 0.1 m on every grid frame): {'met' if res['meets_target'] else 'NOT met'}")
        click.echo(f"wrote {out}")
