"""``twin eval-lanes``: lane-detection accuracy on rendered frames."""
from __future__ import annotations

import click

from twin.cli.options import LIGHTINGS, Bounded, OneOf, config_errors, out_dir_option, seed_option


@click.command("eval-lanes")
@out_dir_option("Folder to write results.json, frames.csv and sample PNGs into (replaced).", required=True)
@click.option("--roads", type=OneOf("twin.scenarios.lane_eval:ROADS", "a road of the evaluation", many=True),
              default="straight,r300,r150", show_default=True, help="Comma-separated roads: straight, r300, r150.")
@click.option("--lighting", "lightings", type=OneOf(LIGHTINGS, "a lighting preset", many=True), default="day,dusk",
              show_default=True, help="Comma-separated lighting presets: day, dusk, night.")
@click.option("--sequence-s", type=Bounded(0, 60, "s"), default=4.0, show_default=True,
              help="Driven (weaving) sequence per road and lighting, scored raw and filtered; 0: none.")
@seed_option("Seed of the sensor noise and the road texture.")
@click.option("--quick", is_flag=True, help="One station and three offsets per road (a smoke run).")
def eval_lanes(out, roads, lightings, sequence_s, seed, quick) -> None:
    """Lane-detection accuracy on rendered frames: offset and heading errors against the truth."""
    from twin.scenarios.lane_eval import LaneEvalConfig, evaluate_lanes
    extra = {"stations_m": (21.0,), "offsets_m": (-0.5, 0.0, 0.5), "headings_deg": (-2.0, 2.0)} if quick else {}
    with config_errors({"roads": "--roads", "road": "--roads", "lightings": "--lighting", "lighting": "--lighting",
                        "sequence_s": "--sequence-s", "seed": "--seed"}):
        cfg = LaneEvalConfig(roads=roads, lightings=lightings, sequence_s=sequence_s, seed=seed, **extra)
    res = evaluate_lanes(cfg, out, progress=True)
    g = res["all"]["grid"]
    click.echo(f"grid: {g['frames']} frames, detection rate {g['detection_rate']:.3f}, offset error RMS "
               f"{g['raw_offset_error_m']['rms']:.3f} m max {g['raw_offset_error_m']['max_abs']:.3f} m, "
               f"heading error RMS {g['raw_heading_error_rad']['rms']:.4f} rad, "
               f"detector {g['median_detect_ms']:.1f} ms/frame")
    if "sequence" in res["all"]:
        s = res["all"]["sequence"]
        click.echo(f"sequence: {s['frames']} frames, offset error RMS raw {s['raw_offset_error_m']['rms']:.3f} m, "
                   f"filtered {s['filtered_offset_error_m']['rms']:.3f} m; heading RMS raw "
                   f"{s['raw_heading_error_rad']['rms']:.4f} rad, filtered "
                   f"{s['filtered_heading_error_rad']['rms']:.4f} rad")
    click.echo(f"target (offset error <= 0.1 m on every grid frame): {'met' if res['meets_target'] else 'NOT met'}")
    click.echo(f"wrote {out}")
