"""sysid.uncertainty_weight: the weight of the sysid uncertainty command as one call."""
import warnings

import control
import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import scipy.signal  # noqa: E402

import sysid  # noqa: E402

B_G, A_G = [0.0, 0.1, 0.05], [1.0, -1.3, 0.45]


def _allpass_case(n=400, seed=0):
    """``y = (1 + 0.3 allpass) G u + d``, ``||d|| = 1e-3 ||y||`` (the level is 0.3 at every frequency)."""
    rng = np.random.default_rng(seed)
    flips = rng.random(n) < 0.1
    flips[0] = False
    u = np.where(np.cumsum(flips) % 2 == 0, 1.0, -1.0)
    z = scipy.signal.lfilter(B_G, A_G, u)
    y = z + 0.3 * scipy.signal.lfilter([-0.5, 1.0], [1.0, -0.5], z)
    e = rng.standard_normal(n)
    alpha = 1e-3 * np.linalg.norm(y)
    return control.tf(B_G, A_G, 1.0), sysid.IOData(y + e * alpha / np.linalg.norm(e), u, 1.0), alpha


def test_constant_method_is_the_certified_gamma():
    G, d, alpha = _allpass_case()
    r = sysid.uncertainty_weight(G, d, method="constant", noise_bound=alpha, x0="zero")
    assert 0.27 < r.gamma_min <= 0.3 * 1.002
    np.testing.assert_allclose(r.parts["l_m"], r.gamma_min)
    assert r.fit.covers and r.noise_bound_source == "given"
    with_delay = sysid.uncertainty_weight(G, d, method="constant", noise_bound=alpha, x0="zero", delay_max=5.0)
    l_th = sysid.delay_bound(with_delay.omega, 5.0)
    np.testing.assert_allclose(with_delay.parts["l_Delta"], (1 + with_delay.parts["l_m"]) * (1 + l_th) - 1)


def test_shaped_method_on_a_real_record_is_below_one_in_the_model_band():
    d = sysid.remove_means(sysid.datasets.load("gas-furnace"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        G = sysid.select_order(d).model
    r = sysid.uncertainty_weight(G, d)
    assert r.method == "shaped" and r.noise_bound_source == "estimated" and r.shape is not None
    mag = r.to_dataframe()["weight"].to_numpy()
    assert mag[0] < 1.0 and mag.max() > 1.0                 # trusted at low frequencies, not up to Nyquist
    assert np.all(mag >= r.parts["l_Delta"] * (1 - 1e-9))    # the cover covers
    const = sysid.uncertainty_weight(G, d, method="constant")
    assert r.parts["l_m"][0] < const.gamma_min              # one number is decided by the worst frequency
    prov = r.provenance()
    assert prov["method"] == "shaped" and prov["gamma_min"] == pytest.approx(r.gamma_min)
    assert "|W| < 1 from" in r.summary()
    assert r.plot() is not None


@pytest.mark.parametrize("kw, match", [({"method": "ucover"}, "method"), ({"rule": "max"}, "rule"),
                                       ({"noise_bound": "guess"}, "noise_bound"), ({"delay_max": -1.0}, "delay_max")])
def test_bad_arguments(kw, match):
    G, d, _ = _allpass_case(100)
    with pytest.raises(ValueError, match=match):
        sysid.uncertainty_weight(G, d, method=kw.pop("method", "constant"), **kw)


def test_estimation_results_are_accepted():
    d = sysid.remove_means(sysid.datasets.load("gas-furnace"))
    res = sysid.estimate_obf(d, n_poles=2, delays=3)
    a = sysid.uncertainty_weight(res, d, method="constant")
    b = sysid.uncertainty_weight(res.model, d, method="constant")
    assert a.gamma_min == pytest.approx(b.gamma_min)
    assert sysid.invalidate(res, d, tol=1e-3).gamma_min == pytest.approx(
        sysid.invalidate(res.model, d, tol=1e-3).gamma_min)


def test_relative_noise_bound_is_taken_on_the_invalidated_samples():
    G, d, _ = _allpass_case(400)
    r = sysid.uncertainty_weight(G, d, method="constant", noise_rel=0.01, x0="zero", max_samples=300)
    assert r.noise_bound == pytest.approx(0.01 * np.linalg.norm(np.asarray(d.y)[:300]))
    assert r.noise_bound_source == "relative" and r.n_samples == 300
    with pytest.raises(ValueError, match="not both"):
        sysid.uncertainty_weight(G, d, noise_bound=0.1, noise_rel=0.01)


def test_the_weight_states_its_informed_band_and_can_grow_outside_it():
    """Below the record's lowest DFT frequency the bound used to be held flat without saying so; now the band
    where the data inform is carried (attribute, summary, provenance) and ``uninformed="grow"`` raises l_m as
    1/omega below it (up to 0.9)."""
    G, d, alpha = _allpass_case(400)
    held = sysid.uncertainty_weight(G, d, method="smith-doyle", noise_bound=alpha, x0="zero")
    lo, hi = held.informed_band
    assert lo == pytest.approx(2 * np.pi / 400, rel=0.2) and hi <= np.pi
    w = held.omega
    below = w < lo
    assert below.sum() >= 5                                          # the default grid reaches below the band
    assert held.provenance()["informed_band_rad_s"] == [lo, hi]
    assert "informed band" in held.summary()
    grown = sysid.uncertainty_weight(G, d, method="smith-doyle", noise_bound=alpha, x0="zero", uninformed="grow")
    at = np.interp(np.log(lo), np.log(w), held.parts["l_m"])
    expect = np.maximum(held.parts["l_m"][below], np.minimum(0.9, at * lo / w[below]))
    np.testing.assert_allclose(grown.parts["l_m"][below], expect, rtol=1e-9)
    np.testing.assert_allclose(grown.parts["l_m"][~below], held.parts["l_m"][~below])
    assert grown.parts["l_m"][0] > 2 * held.parts["l_m"][0]
    with pytest.raises(ValueError, match="uninformed"):
        sysid.uncertainty_weight(G, d, method="smith-doyle", noise_bound=alpha, uninformed="guess")
    with pytest.raises(ValueError, match="informed"):
        sysid.uncertainty_weight(G, d, method="smith-doyle", noise_bound=alpha, informed=(1.0, 0.1))
