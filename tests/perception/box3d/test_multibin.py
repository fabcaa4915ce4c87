import math

import numpy as np
import pytest

from controllers.common import wrap_angle
from perception.camera_model import box_corners
from perception.box3d.multibin import MultiBin, flip_alpha


def test_two_bin_layout():
    mb = MultiBin()
    assert mb.n_bins == 2 and mb.overlap_rad == 0.1
    assert np.allclose(mb.centers_rad, [math.pi / 2, 3 * math.pi / 2])


@pytest.mark.parametrize("n_bins", [2, 4])
def test_round_trip_random(n_bins):
    mb = MultiBin(n_bins, 0.1)
    rng = np.random.default_rng(3)
    alpha = rng.uniform(-math.pi, math.pi, 500)
    conf, cs, mask = mb.encode(alpha)
    assert conf.shape == (500, n_bins) and cs.shape == (500, n_bins, 2) and mask.shape == (500, n_bins)
    assert np.allclose(conf.sum(1), 1.0)
    assert np.all(mask[conf.astype(bool)])
    back = mb.decode(conf, cs)
    assert np.allclose(np.vectorize(wrap_angle)(back - alpha), 0.0, atol=1e-12)
    assert np.all((back >= -math.pi) & (back < math.pi))


def test_round_trip_bin_boundaries_and_overlap():
    mb = MultiBin()
    # local angle = alpha + π; the sector boundaries are at local 0 (alpha −π) and π (alpha 0)
    for alpha in (-math.pi, 0.0, -1e-9, 1e-9, math.pi - 1e-9, math.pi / 2, -math.pi / 2, 0.05, -0.05, 0.099, 3.1):
        conf, cs, mask = mb.encode(alpha)
        assert wrap_angle(mb.decode(conf, cs) - alpha) == pytest.approx(0.0, abs=1e-12)
        # decoding through the *other* covering bin gives the same angle as well
        for i in np.nonzero(mask)[0]:
            c = np.zeros(2)
            c[i] = 1.0
            assert wrap_angle(mb.decode(c, cs) - alpha) == pytest.approx(0.0, abs=1e-12)
    # within 0.1 rad of a boundary both bins cover the angle; outside only one
    assert mb.encode(0.05)[2].all() and mb.encode(-0.05)[2].all() and mb.encode(math.pi - 0.05)[2].all()
    assert mb.encode(1.0)[2].sum() == 1 and mb.encode(-2.0)[2].sum() == 1
    assert not mb.encode(0.15)[2].all()


def test_decode_normalises_and_uses_argmax():
    mb = MultiBin()
    conf, cs, _ = mb.encode(0.7)
    assert mb.decode(conf * 5 - 1, cs * 3.0) == pytest.approx(0.7)


def test_flip_matches_mirrored_geometry():
    """Mirroring the scene (x → −x) maps alpha to π − alpha, and the two-bin encoding keeps its bin."""
    rng = np.random.default_rng(0)
    mb = MultiBin()
    for _ in range(50):
        ry = rng.uniform(-math.pi, math.pi)
        c = np.array([rng.uniform(-6, 6), 1.0, rng.uniform(5, 30)])
        alpha = wrap_angle(ry - math.atan2(c[0], c[2]))
        corners = box_corners(c, (1.7, 0.5, 0.6), ry) * np.array([-1.0, 1.0, 1.0])
        # the mirrored box's length axis: corners 0 − 4 (x = +l/2 minus x = −l/2), see box_corners
        d = corners[0] - corners[4]
        ry_m = math.atan2(-d[2], d[0])
        alpha_m = wrap_angle(ry_m - math.atan2(-c[0], c[2]))
        assert wrap_angle(flip_alpha(alpha) - alpha_m) == pytest.approx(0.0, abs=1e-9)
        conf, cs, _ = mb.encode(alpha)
        conf_f, cs_f, _ = mb.encode(flip_alpha(alpha))
        if min(abs(alpha), abs(abs(alpha) - math.pi)) > 1e-6:       # away from the sector boundary
            assert np.array_equal(conf, conf_f)
            i = int(np.argmax(conf))
            assert cs_f[i, 1] == pytest.approx(-cs[i, 1]) and cs_f[i, 0] == pytest.approx(cs[i, 0])
    assert np.allclose(flip_alpha(flip_alpha(np.array([0.3, -2.0]))), [0.3, -2.0])


@pytest.mark.parametrize("kwargs, field", [({"n_bins": 1}, "n_bins"), ({"overlap_rad": -0.1}, "overlap_rad"),
                                           ({"n_bins": 2, "overlap_rad": 2.0}, "overlap_rad")])
def test_bad_layout(kwargs, field):
    with pytest.raises(ValueError, match=field):
        MultiBin(**kwargs)


def test_bad_inputs():
    mb = MultiBin()
    with pytest.raises(ValueError, match="alpha_rad"):
        mb.encode(float("nan"))
    with pytest.raises(ValueError, match="cos_sin"):
        mb.decode(np.zeros((3, 2)), np.zeros((3, 3, 2)))
    with pytest.raises(ValueError, match="cos_sin"):
        mb.decode(np.array([1.0, 0.0]), np.zeros((2, 2)))
