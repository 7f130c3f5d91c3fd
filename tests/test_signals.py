"""Tests of the plant test signals (issue 3): GBN, its spectrum, PRBS, random binary noise, multisines, `sysid gbn`.

Reference numbers come from outside this code: Tulleken's (1990) GBN statistics (geometric runs, autocorrelation
``(1-2p)^k``, spectrum and its half-power frequency as quoted in method.md §1), the maximum-length-sequence
autocorrelation (Ljung 1999 §13.3), the zero-phase multisine crest factor ``sqrt(2K)``, and an independent dense
computation (a Markov chain over the run age) for the spectrum with a minimum hold.
"""
from __future__ import annotations

import math
import pickle

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest
import scipy.signal
from hypothesis import given, settings, strategies as st

import sysid
from sysid.cli import main as cli_main

N_LONG = 200_000


def runs_of(x):
    x = np.asarray(x)
    edges = np.flatnonzero(np.diff(x) != 0) + 1
    return np.diff(np.concatenate([[0], edges, [x.size]]))


def passes_documented_check(x, p, dt=1.0):
    """The realisation check as the gbn docstring states it, written again here (E[T_sw] = dt/p)."""
    runs = runs_of(x)
    n_sw = runs.size - 1
    n_exp = (x.size - 1) * p
    if not (math.floor(0.8 * n_exp) <= n_sw <= math.ceil(1.2 * n_exp)):
        return False
    tsw = dt / p
    if np.sum(runs * dt > 2.5 * tsw) > math.ceil(n_exp / 10):
        return False
    if np.sum(runs[1:-1] * dt < 0.1 * tsw) > 2 * math.ceil(n_exp / 10):
        return False
    return True


# ----------------------------------------------------------------------------------------------------------------
# GBN statistics on 2e5 samples (the figures)
@pytest.mark.parametrize("p, min_hold", [(0.05, 1), (0.2, 1), (0.5, 1), (0.1, 4)])
def test_gbn_mean_run_length_within_3_percent(p, min_hold):
    u = sysid.gbn(N_LONG, 1, p_switch=p, min_hold=min_hold, rng=11)
    runs = runs_of(u[:, 0])[1:-1]  # complete runs
    assert abs(runs.mean() - 1 / p) <= 0.03 / p
    assert runs.min() >= min_hold


@pytest.mark.parametrize("p", [0.05, 0.2, 0.5])
def test_gbn_autocorrelation_is_geometric(p):
    x = sysid.gbn(N_LONG, 1, p_switch=p, rng=12)[:, 0]
    q = 1 - 2 * p
    for k in range(1, 6):
        r_k = np.mean(x[:-k] * x[k:])
        assert abs(r_k - q ** k) < 0.01, (k, r_k, q ** k)


@pytest.mark.parametrize("p", [0.2, 0.5])
def test_gbn_inputs_uncorrelated(p):
    # sample cross-correlation of independent GBNs has std sqrt((1+q^2)/((1-q^2) N)): 0.0033 at p = 0.2, 0.0022 at
    # p = 0.5 on 2e5 samples (at p = 0.02 it is 0.011, so "below 0.01" is not a property of small p_switch).
    u = sysid.gbn(N_LONG, 3, p_switch=p, rng=13)
    for a in range(3):
        for b in range(a + 1, 3):
            for k in range(-5, 6):
                x, y = (u[:N_LONG - k, a], u[k:, b]) if k >= 0 else (u[-k:, a], u[:N_LONG + k, b])
                assert abs(np.mean(x * y)) < 0.01


def test_gbn_levels_exact_per_input_physical_units():
    levels = [(2.45, 2.55), (0.095, 0.105)]
    u = sysid.gbn(5000, 2, settling_time=8000, dt=60, levels=levels, rng=3)
    assert u.shape == (5000, 2) and u.dtype == float
    for j, (lo, hi) in enumerate(levels):
        assert set(np.unique(u[:, j]).tolist()) == {lo, hi}
    v = sysid.gbn(100, 3, p_switch=0.5, levels=(0.0, 7.0), rng=3)
    assert set(np.unique(v).tolist()) == {0.0, 7.0}


def test_gbn_same_seed_same_signal():
    a = sysid.gbn(3000, 2, p_switch=0.05, rng=42)
    b = sysid.gbn(3000, 2, p_switch=0.05, rng=np.random.default_rng(42))
    c = sysid.gbn(3000, 2, p_switch=0.05, rng=43)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # the same design given three ways gives the same signal
    d = sysid.gbn(3000, 2, mean_switch_time=20.0, rng=42)
    e = sysid.gbn(3000, 2, settling_time=60.0, rng=42)  # Zhu: E[T_sw] = T98/3 = 20 s
    np.testing.assert_array_equal(a, d)
    np.testing.assert_array_equal(a, e)


def test_gbn_design_rules_for_the_column():
    # method.md §1: T98 ~ 8000 s gives E[T_sw] ~ 2700 s and p_sw ~ 0.022 at h = 60 s (Zhu)
    d = sysid.gbn_design(settling_time=8000, dt=60)
    assert d.rule == "zhu" and d.p_switch == pytest.approx(0.0225)
    assert d.mean_switch_time == pytest.approx(8000 / 3)
    # Tulleken's rules (Delft implementation): dt/ts, 5 dt/ts, 3 dt/ts
    assert sysid.gbn_design(settling_time=8000, dt=60, rule="tulleken-overdamped").p_switch == pytest.approx(60 / 8000)
    assert sysid.gbn_design(settling_time=8000, dt=60, rule="tulleken-oscillatory").p_switch == pytest.approx(
        5 * 60 / 8000)
    assert sysid.gbn_design(settling_time=8000, dt=60, rule="tulleken-nonminimum-phase").p_switch == pytest.approx(
        3 * 60 / 8000)
    assert "zhu" in d.summary()


def test_gbn_realisation_check_redraws_from_the_same_generator():
    # the plant test: 720 samples of 60 s, 16 expected switches; many raw draws fail the check
    n, p = 720, 0.0225
    gen = np.random.default_rng(5)
    raw = [sysid.gbn(n, 1, p_switch=p, dt=60, check=False, rng=gen)[:, 0] for _ in range(40)]
    verdicts = [passes_documented_check(x, p, 60) for x in raw]
    assert not all(verdicts) and any(verdicts)
    first = raw[verdicts.index(True)]
    checked = sysid.gbn(n, 1, p_switch=p, dt=60, rng=5)[:, 0]
    np.testing.assert_array_equal(checked, first)
    # a seed whose first draw fails gives up with one try, naming the cap
    bad_seed = next(s for s in range(100)
                    if not passes_documented_check(sysid.gbn(n, 1, p_switch=p, dt=60, check=False, rng=s)[:, 0],
                                                   p, 60))
    with pytest.raises(ValueError, match="max_tries"):
        sysid.gbn(n, 1, p_switch=p, dt=60, rng=bad_seed, max_tries=1)


def test_gbn_checked_realisations_pass_for_every_seed():
    for seed in range(20):
        u = sysid.gbn(720, 2, settling_time=8000, dt=60, rng=seed)
        for j in range(2):
            assert passes_documented_check(u[:, j], 0.0225, 60)


@given(n=st.integers(1, 1500), p=st.floats(0.01, 1.0), m=st.integers(1, 6), lo=st.floats(-1e3, 1e3),
       width=st.floats(1e-3, 1e3), seed=st.integers(0, 2 ** 32 - 1))
@settings(max_examples=60, deadline=None)
def test_gbn_properties(n, p, m, lo, width, seed):
    p = min(p, 1.0 / m)
    hi = lo + width
    u = sysid.gbn(n, 2, p_switch=p, min_hold=m, levels=(lo, hi), rng=seed, check=False)
    assert u.shape == (n, 2)
    assert np.all((u == lo) | (u == hi))
    for j in range(2):
        runs = runs_of(u[:, j])
        if runs.size > 2:
            assert runs[1:-1].min() >= m
    np.testing.assert_array_equal(u, sysid.gbn(n, 2, p_switch=p, min_hold=m, levels=(lo, hi), rng=seed,
                                               check=False))


# ----------------------------------------------------------------------------------------------------------------
# GBN spectrum
def test_gbn_spectrum_closed_form_matches_autocorrelation_sum():
    p, h, a = 0.1, 60.0, 0.05
    q = 1 - 2 * p
    w = np.linspace(0, np.pi / h, 37)
    k = np.arange(-400, 401)
    dense = h * a * a * np.real(np.exp(-1j * np.outer(w, k) * h) @ (q ** np.abs(k)))
    np.testing.assert_allclose(sysid.gbn_spectrum(w, p, h, a), dense, rtol=1e-10)


def test_gbn_spectrum_white_and_half_power_frequency():
    h = 60.0
    np.testing.assert_allclose(sysid.gbn_spectrum([0.0, 0.01, 0.05], 0.5, h, 2.0), 4.0 * h)
    for p in (0.01, 0.0225, 0.1):
        q = 1 - 2 * p
        wc = math.acos(1 - (1 - q) ** 2 / (2 * q)) / h  # method.md §1
        phi0, phic = sysid.gbn_spectrum([0.0, wc], p, h, 1.0)
        assert phic == pytest.approx(phi0 / 2, rel=1e-12)
        assert wc == pytest.approx(2 * p / ((1 - p) * h), rel=0.05 + p)


@pytest.mark.parametrize("p, m", [(0.05, 1), (0.1, 1), (0.05, 5), (0.2, 3)])
def test_gbn_spectrum_integrates_to_variance(p, m):
    h, a = 10.0, 0.3
    w = np.linspace(-np.pi / h, np.pi / h, 400_001)
    assert np.trapezoid(sysid.gbn_spectrum(w, p, h, a, min_hold=m), w) / (2 * np.pi) == pytest.approx(a * a,
                                                                                                      rel=1e-6)


@pytest.mark.parametrize("p, m", [(0.05, 4), (0.2, 3), (0.25, 2)])
def test_gbn_spectrum_with_min_hold_matches_markov_chain(p, m):
    # independent dense computation: a Markov chain over the age of the current run (1..m, m meaning >= m);
    # R(k) = pi' M^k 1 with M the sign-weighted transition matrix
    pt = 1.0 / (1.0 / p - (m - 1))
    P = np.zeros((m, m))
    M = np.zeros((m, m))
    for age in range(m - 1):
        P[age, age + 1] = M[age, age + 1] = 1.0
    P[m - 1, 0], M[m - 1, 0] = pt, -pt
    P[m - 1, m - 1] = M[m - 1, m - 1] = 1.0 - pt
    evals, evecs = np.linalg.eig(P.T)
    pi = np.real(evecs[:, np.argmin(abs(evals - 1))])
    pi /= pi.sum()
    K = 3000
    R = np.empty(K + 1)
    v = np.ones(m)
    for k in range(K + 1):
        R[k] = pi @ v
        v = M @ v
    assert abs(R[-1]) < 1e-12
    h = 1.0
    w = np.linspace(0.0, np.pi, 41)
    kk = np.arange(1, K + 1)
    dense = h * (R[0] + 2 * np.cos(np.outer(w, kk)) @ R[1:])
    np.testing.assert_allclose(sysid.gbn_spectrum(w, p, h, 1.0, min_hold=m), dense, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("p, m", [(0.05, 1), (0.05, 5)])
def test_gbn_spectrum_matches_welch(p, m):
    dt, lo, hi = 60.0, 1.0, 3.0
    u = sysid.gbn(N_LONG, 1, p_switch=p, min_hold=m, dt=dt, levels=(lo, hi), rng=7)[:, 0]
    f, pxx = scipy.signal.welch(u - 2.0, fs=1 / dt, nperseg=2048)
    w = 2 * np.pi * f[1:]
    ratio = pxx[1:] / (2 * sysid.gbn_spectrum(w, p, dt, 1.0, min_hold=m))
    assert np.median(ratio) == pytest.approx(1.0, abs=0.03)


# ----------------------------------------------------------------------------------------------------------------
# bad input: ValueError naming the argument
@pytest.mark.parametrize("kwargs, name", [
    (dict(p_switch=0.0), "p_switch"),
    (dict(p_switch=1.5), "p_switch"),
    (dict(p_switch=-0.2), "p_switch"),
    (dict(p_switch=float("nan")), "p_switch"),
    (dict(mean_switch_time=0.5, dt=1.0), "mean_switch_time"),
    (dict(mean_switch_time=30.0, dt=60.0), "mean_switch_time"),
    (dict(p_switch=0.1, settling_time=100.0), "p_switch, .*settling_time"),
    (dict(p_switch=0.1, mean_switch_time=10.0), "p_switch, mean_switch_time"),
    (dict(), "exactly one of p_switch"),
    (dict(p_switch=0.1, levels=(0.0, float("nan"))), "levels"),
    (dict(p_switch=0.1, levels=(-float("inf"), 1.0)), "levels"),
    (dict(p_switch=0.1, levels=(1.0, 1.0)), "levels"),
    (dict(p_switch=0.1, levels=[(0, 1), (0, 1), (0, 1)]), "levels"),
    (dict(p_switch=0.1, rule="zhu"), "rule"),
    (dict(settling_time=100.0, rule="fast"), "rule"),
    (dict(settling_time=2.0, dt=1.0), "settling_time"),
    (dict(p_switch=0.5, min_hold=3), "min_hold"),
    (dict(p_switch=0.1, min_hold=0), "min_hold"),
    (dict(p_switch=0.1, dt=0.0), "dt"),
    (dict(p_switch=0.1, max_tries=0), "max_tries"),
])
def test_gbn_bad_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        sysid.gbn(100, 2, **kwargs)


def test_gbn_zero_samples_and_unknown_keyword():
    with pytest.raises(ValueError, match="n_samples"):
        sysid.gbn(0, p_switch=0.1)
    with pytest.raises(ValueError, match="n_inputs"):
        sysid.gbn(10, 0, p_switch=0.1)
    with pytest.raises(TypeError):
        sysid.gbn(10, p_switch=0.1, seed=1)
    with pytest.raises(TypeError, match="rng"):
        sysid.gbn(10, p_switch=0.1, rng="seed")
    with pytest.raises(ValueError, match="p_switch"):
        sysid.gbn_spectrum([0.1], 0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="amplitude"):
        sysid.gbn_spectrum([0.1], 0.1, 1.0, -1.0)
    with pytest.raises(ValueError, match="omega"):
        sysid.gbn_spectrum([np.nan], 0.1, 1.0, 1.0)


# ----------------------------------------------------------------------------------------------------------------
# PRBS and random binary noise
@pytest.mark.parametrize("order", [5, 7, 10])
def test_prbs_is_a_maximum_length_sequence(order):
    P = 2 ** order - 1
    x = sysid.prbs(2 * P, order=order)[:, 0]
    np.testing.assert_array_equal(x[:P], x[P:])  # periodic
    assert x[:P].sum() == 1  # one more 1 than -1 in a period
    r = np.array([np.mean(x[:P] * np.roll(x[:P], k)) for k in range(P)])
    assert r[0] == 1.0
    np.testing.assert_allclose(r[1:], -1.0 / P, atol=1e-15)
    np.testing.assert_array_equal((x[:P] > 0).astype(np.uint8), scipy.signal.max_len_seq(order)[0])


def test_prbs_clock_levels_inputs_and_default_order():
    order, clock = 6, 4
    P = 2 ** order - 1
    u = sysid.prbs(3 * P * clock, 2, order=order, clock=clock, levels=[(0.0, 1.0), (-0.005, 0.005)])
    assert set(np.unique(u[:, 0]).tolist()) == {0.0, 1.0} and set(np.unique(u[:, 1]).tolist()) == {-0.005, 0.005}
    np.testing.assert_array_equal(u[:P * clock], u[P * clock:2 * P * clock])
    assert np.all(runs_of(u[:, 0])[1:-1] % clock == 0)
    # two inputs: the same MLS shifted by floor(P/2) bits, so small-lag cross-correlation over a period is -1/P
    x = np.where(u[:P * clock:clock, 0] > 0.5, 1.0, -1.0)
    y = np.where(u[:P * clock:clock, 1] > 0, 1.0, -1.0)
    for k in range(-5, 6):
        assert np.mean(x * np.roll(y, k)) == pytest.approx(-1.0 / P)
    assert sysid.prbs(1000).shape == (1000, 1)
    assert np.array_equal(sysid.prbs(1000)[:511], sysid.prbs(511, order=9))  # order 9: largest period <= 1000
    for bad, name in [(dict(order=1), "order"), (dict(order=33), "order"), (dict(clock=0), "clock"),
                      (dict(levels=(1, 0)), "levels")]:
        with pytest.raises(ValueError, match=name):
            sysid.prbs(100, **bad)
    with pytest.raises(ValueError, match="n_samples"):
        sysid.prbs(0)


def test_rbs_white_binary_and_clock_spectrum():
    u = sysid.rbs(N_LONG, 2, levels=(-2.0, 2.0), rng=1)
    assert set(np.unique(u).tolist()) == {-2.0, 2.0}
    for k in range(1, 6):
        assert abs(np.mean(u[:-k, 0] * u[k:, 0])) / 4 < 0.01
    assert abs(np.mean(u[:, 0] * u[:, 1])) / 4 < 0.01
    np.testing.assert_array_equal(u, sysid.rbs(N_LONG, 2, levels=(-2.0, 2.0), rng=1))
    c, h = 5, 2.0
    v = sysid.rbs(N_LONG, 1, clock=c, rng=2)[:, 0]
    assert np.all(runs_of(v)[1:-1] % c == 0)
    f, pxx = scipy.signal.welch(v, fs=1 / h, nperseg=1024)
    w = 2 * np.pi * f[1:]
    theory = h * np.sin(c * w * h / 2) ** 2 / (c * np.sin(w * h / 2) ** 2)
    keep = theory > 0.05 * theory.max()  # away from the nulls of the hold
    assert np.median(pxx[1:][keep] / (2 * theory[keep])) == pytest.approx(1.0, abs=0.03)
    with pytest.raises(ValueError, match="clock"):
        sysid.rbs(10, clock=0)


# ----------------------------------------------------------------------------------------------------------------
# multisine
def test_multisine_spectrum_zero_outside_band_over_whole_periods():
    dt, P, n_per = 2.0, 600, 3
    band = (0.01, 0.3)
    ms = sysid.multisine(n_per * P, 2, band=band, dt=dt, period=P, levels=[(-1, 1), (-0.1, 0.1)])
    X = np.fft.rfft(ms.signal, axis=0)
    w = 2 * np.pi * np.fft.rfftfreq(n_per * P, dt)
    inside = (w >= band[0]) & (w <= band[1])
    assert np.abs(X[~inside]).max() <= 1e-12 * np.abs(X).max()
    for j in range(2):
        lines = np.flatnonzero(np.abs(X[:, j]) > 1e-9 * np.abs(X[:, j]).max())
        np.testing.assert_array_equal(lines, n_per * ms.harmonics[j])  # only this input's lines
        np.testing.assert_allclose(ms.frequencies(j), w[lines])
    assert set(ms.harmonics[0]).isdisjoint(ms.harmonics[1])
    all_band = np.flatnonzero((np.arange(1, P // 2) * 2 * np.pi / (P * dt) >= band[0])
                              & (np.arange(1, P // 2) * 2 * np.pi / (P * dt) <= band[1])) + 1
    np.testing.assert_array_equal(np.sort(np.concatenate(ms.harmonics)), all_band)
    # disjoint spectra: exactly uncorrelated over a period at every lag
    x, y = ms.signal[:P, 0], ms.signal[:P, 1]
    cc = np.fft.irfft(np.fft.rfft(x) * np.conj(np.fft.rfft(y)), n=P)
    assert np.abs(cc).max() < 1e-12
    np.testing.assert_array_equal(ms.signal[:P], ms.signal[P:2 * P])


def test_multisine_crest_factor_and_levels():
    K_band = (0.0, np.pi * 0.5)
    zero = sysid.multisine(1000, band=K_band, phases="zero")
    K = zero.harmonics[0].size
    assert zero.crest_factor[0] == pytest.approx(math.sqrt(2 * K), rel=1e-12)  # all cosines in phase
    schroeder = sysid.multisine(1000, band=K_band)
    assert schroeder.phase_rule == "schroeder"
    random_cf = [sysid.multisine(1000, band=K_band, phases="random", rng=s).crest_factor[0] for s in range(10)]
    assert schroeder.crest_factor[0] < 2.0 < np.median(random_cf)
    for ms in (zero, schroeder):
        x = ms.signal[:, 0]
        assert ms.crest_factor[0] == pytest.approx(np.abs(x).max() / np.sqrt(np.mean(x ** 2)), rel=1e-12)
    ms = sysid.multisine(500, 2, band=(0.1, 1.0), levels=[(2.45, 2.55), (0.0, 1.0)])
    for j, (lo, hi) in enumerate([(2.45, 2.55), (0.0, 1.0)]):
        x = ms.signal[:, j]
        assert lo - 1e-12 <= x.min() and x.max() <= hi + 1e-12
        assert np.abs(x - (lo + hi) / 2).max() == pytest.approx((hi - lo) / 2, rel=1e-12)
        assert x.mean() == pytest.approx((lo + hi) / 2, abs=1e-12 * (hi - lo) + 1e-15)


def test_multisine_result_api(tmp_path):
    import matplotlib.pyplot as plt

    ms = sysid.multisine(400, 2, band=(0.1, 1.0), dt=1.0)
    assert "crest factor" in ms.summary()
    df = ms.to_dataframe()
    assert list(df.columns) == ["input", "harmonic", "omega", "amplitude", "phase"]
    assert len(df) == sum(h.size for h in ms.harmonics)
    np.testing.assert_array_equal(np.asarray(ms), ms.signal)
    assert not ms.signal.flags.writeable
    back = pickle.loads(pickle.dumps(ms))
    np.testing.assert_array_equal(back.signal, ms.signal)
    fig, ax = plt.subplots()
    assert len(ms.plot(ax)) == 2 and len(ms.plot(ax, kind="time")) == 2
    plt.close(fig)
    with pytest.raises(ValueError, match="kind"):
        ms.plot(kind="bode")


@given(P=st.integers(16, 600), lo=st.floats(0.0, 3.0), width=st.floats(0.0, 3.0), n_in=st.integers(1, 3))
@settings(max_examples=40, deadline=None)
def test_multisine_band_property(P, lo, width, n_in):
    hi = min(lo + width, 3.1)
    step = 2 * np.pi / P
    k = np.arange(1, (P + 1) // 2)
    n_lines = np.count_nonzero((k * step >= lo) & (k * step <= hi))
    if n_lines < n_in:
        with pytest.raises(ValueError, match="band"):
            sysid.multisine(2 * P, n_in, band=(lo, hi), period=P)
        return
    ms = sysid.multisine(2 * P, n_in, band=(lo, hi), period=P)
    X = np.fft.rfft(ms.signal, axis=0)
    w = 2 * np.pi * np.fft.rfftfreq(2 * P)
    outside = (w < lo - 1e-9) | (w > hi + 1e-9)
    assert np.abs(X[outside]).max(initial=0.0) <= 1e-11 * np.abs(X).max()


@pytest.mark.parametrize("kwargs, name", [
    (dict(band=(2.0, 1.0)), "band"),
    (dict(band=(0.0, 4.0)), "band"),  # beyond Nyquist pi/dt
    (dict(band=(0.001, 0.002)), "band"),  # no DFT line inside
    (dict(band=(0.1, float("nan"))), "band"),
    (dict(band=(0.1, 1.0), phases="flat"), "phases"),
    (dict(band=(0.1, 1.0), rng=1), "rng"),
    (dict(band=(0.1, 1.0), period=200), "period"),
    (dict(band=(0.1, 1.0), levels=(0, np.inf)), "levels"),
    (dict(band=(0.1, 1.0), dt=-1), "dt"),
])
def test_multisine_bad_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        sysid.multisine(100, **kwargs)


def test_multisine_zero_samples():
    with pytest.raises(ValueError, match="n_samples"):
        sysid.multisine(0, band=(0.1, 1.0))


# ----------------------------------------------------------------------------------------------------------------
# the `sysid gbn` command
def _cli(args, capsys):
    rc = cli_main(args)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_schedule_round_trip_with_timestamps(tmp_path, capsys):
    plan, png = tmp_path / "plan.csv", tmp_path / "plan.png"
    rc, out, err = _cli(["gbn", "--inputs", "2", "--samples", "720", "--dt", "60", "--settling-time", "8000",
                         "--levels", "2.45,2.55", "0.095,0.105", "--names", "reflux_ratio,acetic_acid_feed",
                         "--units=-,mol/s", "--seed", "1", "--start", "2004-09-09T08:00", "-o", str(plan),
                         "--plot", str(png)], capsys)
    assert rc == 0, err
    assert png.stat().st_size > 0
    lines = plan.read_text().splitlines()
    assert lines[0] == "time,reflux_ratio [-],acetic_acid_feed [mol/s]"
    assert lines[1].startswith("2004-09-09T08:00:00,") and lines[2].startswith("2004-09-09T08:01:00,")
    expected = sysid.gbn(720, 2, settling_time=8000, dt=60, levels=[(2.45, 2.55), (0.095, 0.105)], rng=1)
    # read_csv needs at least one output: read the second input as the "output" column
    data = sysid.read_csv(plan, inputs=["reflux_ratio"], outputs=["acetic_acid_feed"], time="time")
    assert data.dt == 60.0 and data.n_samples == 720
    assert data.start_time == pd.Timestamp("2004-09-09T08:00:00")
    assert data.input_units == ["-"] and data.output_units == ["mol/s"]
    np.testing.assert_array_equal(data.u[:, 0], expected[:, 0])
    np.testing.assert_array_equal(data.y[:, 0], expected[:, 1])


def test_cli_seconds_defaults_and_no_overwrite(tmp_path, capsys):
    plan = tmp_path / "plan.csv"
    base = ["gbn", "--inputs", "2", "--samples", "500", "--dt", "10", "--p-switch", "0.1", "--levels=-1,1;0,5",
            "-o", str(plan)]
    assert _cli(base + ["--seed", "3"], capsys)[0] == 0
    frame = pd.read_csv(plan)
    assert list(frame.columns) == ["time", "u1", "u2"]
    np.testing.assert_array_equal(frame["time"].to_numpy(), np.arange(500) * 10.0)
    np.testing.assert_array_equal(frame[["u1", "u2"]].to_numpy(),
                                  sysid.gbn(500, 2, p_switch=0.1, dt=10, levels=[(-1, 1), (0, 5)], rng=3))
    data = sysid.read_csv(plan, inputs=["u1"], outputs=["u2"], time="time")
    assert data.dt == 10.0 and data.t0 == 0.0 and data.input_units == [""]
    before = plan.read_bytes()
    rc, _, err = _cli(base + ["--seed", "4"], capsys)
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "--force" in err
    assert plan.read_bytes() == before
    assert _cli(base + ["--seed", "4", "--force"], capsys)[0] == 0
    assert plan.read_bytes() != before


@pytest.mark.parametrize("extra, name", [
    (["--p-switch", "1.5"], "p_switch"),
    (["--p-switch", "0"], "p_switch"),
    (["--mean-switch-time", "30"], "mean_switch_time"),
    (["--p-switch", "0.1", "--levels", "0,nan"], "levels"),
    (["--p-switch", "0.1", "--levels", "0,1", "0,2", "0,3"], "levels"),
    (["--p-switch", "0.1", "--rule", "zhu"], "rule"),
    (["--p-switch", "0.1", "--names", "a"], "names"),
    (["--p-switch", "0.1", "--start", "yesterday-ish"], "start"),
])
def test_cli_bad_input_one_line(tmp_path, capsys, extra, name):
    plan = tmp_path / "plan.csv"
    rc, _, err = _cli(["gbn", "--inputs", "2", "--samples", "100", "--dt", "60", "-o", str(plan)] + extra, capsys)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and name in err
    assert not plan.exists() and not list(tmp_path.iterdir())


def test_cli_zero_samples(tmp_path, capsys):
    rc, _, err = _cli(["gbn", "--samples", "0", "--p-switch", "0.1", "-o", str(tmp_path / "p.csv")], capsys)
    assert rc == 2 and "samples" in err and len(err.strip().splitlines()) == 1


def test_cli_nothing_written_when_the_plot_cannot_be(tmp_path, capsys):
    plan = tmp_path / "plan.csv"
    rc, _, err = _cli(["gbn", "--samples", "100", "--p-switch", "0.1", "-o", str(plan),
                       "--plot", str(tmp_path / "missing" / "plan.png")], capsys)
    assert rc == 1 and len(err.strip().splitlines()) == 1
    assert not plan.exists()
