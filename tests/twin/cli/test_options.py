"""``twin.cli.options``: the click types, the translation of config errors into option names, and the
constants that mirror the domain's (so that ``--help`` needs no domain import)."""
from __future__ import annotations

import click
import pytest

from twin.cli import options as o


def _convert(t: click.ParamType, value):
    return t.convert(value, None, None)


@pytest.mark.parametrize("t, good, bad", [
    (o.Bounded(0, 40, "m/s", lo_open=True), ["40", "1e-9", 3], ["0", "-1", "40.0001", "nan", "inf", "x", True]),
    (o.Bounded(0, 10, integer=True), ["0", "10", "7.0"], ["1.5", "11", "-1", "nan"]),
    (o.Bounded(64, 1920, "px", integer=True, multiple_of=32), ["64", "416", "1920"], ["100", "32", "1952"]),
    (o.Bounded(0, 1, lo_open=True, hi_open=True), ["0.5"], ["0", "1"]),
    (o.Magnitude(20, 5000, "m"), ["20", "-20", "-5000", "150"], ["19.9", "-19.9", "0", "5000.1", "nan", "-inf"]),
])
def test_number_types_accept_their_range_and_refuse_the_rest(t, good, bad):
    for v in good:
        assert t.contains(float(v)) and _convert(t, v) == (int(float(v)) if t.integer else float(v))
    for v in bad:
        with pytest.raises(click.BadParameter) as err:
            _convert(t, v)
        assert t.describe() in str(err.value)


def test_describe_shows_the_range_with_units():
    assert o.Bounded(0, 40, "m/s", lo_open=True).describe() == "0 < x ≤ 40 m/s"
    assert o.Bounded(0, 2**32 - 1, integer=True).describe() == "0 ≤ x ≤ 4294967295"
    assert o.Magnitude(20, 5000, "m").describe() == "20 ≤ |x| ≤ 5000 m"
    assert "multiple of 32" in o.Bounded(64, 1920, "px", integer=True, multiple_of=32).describe()


def test_one_of_reads_its_choices_lazily_and_splits_lists():
    t = o.OneOf("twin.scenarios.lane_eval:ROADS", "a road", many=True)
    assert _convert(t, "straight, r150") == ("straight", "r150")
    for bad in ("oval", ",", "straight,straight"):
        with pytest.raises(click.BadParameter):
            _convert(t, bad)
    rate = o.OneOf((125_000, 500_000), "a standard CAN bit rate", cast=int)
    assert _convert(rate, "500000") == 500_000 and _convert(rate, 125_000) == 125_000
    with pytest.raises(click.BadParameter, match="not a standard CAN bit rate"):
        _convert(rate, "500000.5")


def test_usage_error_names_options_not_config_fields():
    from twin.scenarios.braking import BrakeScenario
    with pytest.raises(click.UsageError) as err:
        with o.config_errors(o.BRAKE_FIELDS):
            BrakeScenario(stop_distance_m=40.0)
    msg = err.value.format_message()
    assert "--stop-distance 40.0" in msg and "--pedestrian-distance 30.0" in msg
    assert "_m" not in msg and "stop_distance" not in msg
    with pytest.raises(click.UsageError) as err:
        with o.config_errors(o.BRAKE_FIELDS):
            BrakeScenario(speed_mps=50.0)
    msg = err.value.format_message()
    assert msg.startswith("--speed 50.0") and "40" in msg and "speed_mps" not in msg


def test_usage_error_of_a_plain_value_error():
    err = o.usage_error(ValueError("duration_s=0.01 at fps=15: shorter than one frame; allowed duration_s ≥ 1/fps"),
                        {"duration_s": "--duration", "fps": "--fps"})
    assert err.format_message() == ("--duration 0.01 at --fps 15: shorter than one frame; allowed --duration ≥ "
                                    "1/fps")


def test_constants_match_the_domain():
    from controllers.dbw.bus import DEFAULT_BITRATE
    from controllers.dbw.frame_log import WRITERS
    from twin.cli.perception import REALISM_SOURCES
    from twin.cli.scenes import SCENE_NAMES
    from twin.scenarios.realism_eval import SOURCES
    from twin.scenarios.render_scenes import SCENES
    from twin.scene.compose import CameraRig
    from twin.scene.lighting import LIGHTING
    assert o.DEFAULT_BITRATE_BPS == DEFAULT_BITRATE and o.LOG_SUFFIXES == tuple(WRITERS)
    assert set(o.LIGHTINGS) == set(LIGHTING) and set(SCENE_NAMES) == set(SCENES)
    assert tuple(REALISM_SOURCES) == tuple(SOURCES)
    rig = CameraRig()
    assert o.CAMERA_RIG_DEFAULTS == {k: getattr(rig, k) for k in o.CAMERA_RIG_DEFAULTS}


def test_surfaces_match_the_tyre_presets():
    from twin.scenarios.braking import BrakeScenario
    assert set(o.SURFACES) == set(BrakeScenario.model_fields["surface"].annotation.__args__)


def test_dataset_split_sizes():
    from twin.scenarios.dataset import DatasetConfig
    assert (DatasetConfig(n=2).n_train_images, DatasetConfig(n=2).n_val_images) == (2, 0)
    assert (DatasetConfig(n=6, val_fraction=0.34).n_train_images, DatasetConfig(n=6, val_fraction=0.34).n_val_images) \
        == (4, 2)
    assert DatasetConfig(n=1, val_fraction=0.99).n_train_images == 0


def test_config_classes_refuse_runs_that_write_no_frame():
    from twin.scenarios.perception_eval import PerceptionEvalConfig
    from twin.scenarios.render_scenes import SceneOptions
    with pytest.raises(ValueError, match="fewer than one frame"):
        PerceptionEvalConfig(seconds_per_range=0.1, fps=1.0)
    PerceptionEvalConfig(seconds_per_range=1.0, fps=1.0)
    with pytest.raises(ValueError, match="shorter than one frame"):
        SceneOptions(duration_s=0.01, fps=15.0)
    SceneOptions(duration_s=1 / 15, fps=15.0)


def test_usage_error_leaves_english_words_alone():
    err = o.usage_error(ValueError("road='curved': maneuver 'step' runs on a straight road only"),
                        {"road": "--road", "maneuver": "--maneuver"})
    assert err.format_message() == "--road 'curved': maneuver 'step' runs on a straight road only"
