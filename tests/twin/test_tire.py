import numpy as np
import pytest

from twin.vehicle.tire import SURFACES, TireParams, cornering_stiffness_n_per_rad, magic_formula, peak_slip, surface


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_pure_slip_curve_peaks_at_mu(name):
    s = SURFACES[name]
    k = np.linspace(0, 1, 2001)
    f = magic_formula(k, s.b, s.c, s.e)
    assert f.max() <= 1.0 + 1e-12
    assert f[np.argmin(np.abs(k - peak_slip(s.b, s.c, s.e)))] == pytest.approx(f.max(), abs=2e-3)
    assert np.allclose(magic_formula(-k, s.b, s.c, s.e), -f)


def test_presets_are_ordered_by_grip():
    mus = [SURFACES[n].mu for n in ("dry", "wet", "snow", "ice")]
    assert mus == sorted(mus, reverse=True)
    with pytest.raises(ValueError, match=r"surface='mud': allowed"):
        surface("mud")


def test_cornering_stiffness_formula():
    dry = SURFACES["dry"]
    c = cornering_stiffness_n_per_rad(4000.0, dry, TireParams())
    assert c == pytest.approx(10.0 * 1.9 * 1.0 * 4000.0)
    # load sensitivity: stiffness per newton of load falls with load
    assert cornering_stiffness_n_per_rad(6000.0, dry) / 6000.0 < c / 4000.0


def test_twin_axle_cornering_stiffness_uses_simulated_static_loads(paper_twin):
    loads = paper_twin.static_loads_n
    assert loads.sum() == pytest.approx(1725.0 * 9.81, rel=0.002)
    assert loads[0] / loads.sum() * 2 == pytest.approx(0.57, abs=0.005)
    cf, cr = paper_twin.axle_cornering_stiffness_n_per_rad()
    assert cf == pytest.approx(179_451, rel=0.01) and cr == pytest.approx(139_668, rel=0.01)
