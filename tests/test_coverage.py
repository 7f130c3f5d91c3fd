"""Confidence regions of GOBF estimates whose poles were searched (docs/method.md §4.5).

The pole part of the covariance is checked against quantities nobody here computed: finite differences of the
least-squares fit with fixed, perturbed poles (the public ``estimate_obf(poles=...)`` path) for the derivative of the
response and for the information matrix of the projected cost, and a Monte Carlo over noise realisations for the
coverage of the bounds.
"""
import warnings

import control
import numpy as np
import pytest

import sysid
from sysid.estimation._polecov import PoleUncertainty


def _plant_2x2():
    """A 2x2 discrete plant whose columns have the pole sets P1 (input 1) and P2 (input 2)."""
    P1 = np.array([0.95, 0.7])
    P2 = np.array([0.9 + 0.2j, 0.9 - 0.2j, 0.5])
    num = [[[0.05, 0.02], [0.02, 0.01, 0.03]], [[-0.1, 0.08], [0.04, -0.01, 0.0]]]
    den = [[np.poly(P1).real, np.poly(P2).real]] * 2
    return control.ss(control.tf(num, den, 1.0)), P1, P2


def _siso():
    return control.ss(control.tf([0.05, 0.02], np.poly([0.95, 0.7]).real, 1.0))


def _simulate(G, u, delays=None):
    """Output of *G* to *u* from rest, input j delayed by ``delays[i, j]`` samples on the way to output i."""
    if delays is None:
        return sysid._lti.simulate(G, u)
    y = np.zeros((len(u), G.noutputs))
    for i in range(G.noutputs):
        for j in range(G.ninputs):
            d = int(delays[i][j])
            uj = np.r_[np.zeros(d), u[:len(u) - d, j]][:, None]
            y[:, i] += sysid._lti.simulate(G[i, j], uj)[:, 0]
    return y


def _data(G, u, rel_noise, rng, n_exp=1, delays=None):
    """*n_exp* experiments (the record of *u* cut in equal parts), each from rest, with white output noise of
    *rel_noise* times each output's standard deviation."""
    parts = np.array_split(u, n_exp)
    out = []
    for up in parts:
        y0 = _simulate(G, up, delays)
        y = y0 + rel_noise * y0.std(axis=0) * rng.standard_normal(y0.shape)
        out.append(sysid.IOData(y=y, u=up, dt=1.0))
    return out[0] if n_exp == 1 else out


def _poles_of(groups):
    """Per input: the roots of its group denominators (``z^-1`` polynomials ``[1, a1(, a0)]``)."""
    return [np.concatenate([np.roots(d) for d in dens]) for dens in groups]


def _perturbed(groups, k, h):
    """*groups* with the k-th denominator coefficient (input-major, group by group) moved by *h*."""
    out, pos = [], 0
    for dens in groups:
        row = []
        for d in dens:
            d = d.copy()
            for m in range(1, len(d)):
                if pos == k:
                    d[m] += h
                pos += 1
            row.append(d)
        out.append(row)
    return out


def _refit(data, groups, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sysid.estimate_obf(data, poles=_poles_of(groups), regularization="none", **kw)


def _searched_mimo():
    G, _, _ = _plant_2x2()
    rng = np.random.default_rng(3)
    u = rng.standard_normal((600, 2))
    kw = dict(delays=[[1, 0], [2, 1]])
    data = _data(G, u, 1e-6, rng, n_exp=2, delays=kw["delays"])
    res = sysid.estimate_obf(data, n_poles=[2, 3], regularization="none", **kw)
    return res, data, kw


def test_pole_part_matches_finite_differences_of_the_refit():
    """The pole share of Cov(Re G, Im G) equals g' cov_poles g with g the central finite difference of the
    frequency response of the least-squares fit at perturbed, fixed poles (two experiments, dead times, MIMO;
    the data are nearly noise-free, where the linearisation of the refit is exact)."""
    res, data, kw = _searched_mimo()
    pu = res._pole_unc
    assert isinstance(pu, PoleUncertainty) and pu.n_params == 5      # one pair on input 1; a pair + a real on 2
    w = np.logspace(-2, np.log10(3.0), 9)
    h = 1e-6
    grads = []
    for k in range(pu.n_params):
        Gp = _refit(data, _perturbed(pu.groups, k, h), **kw).frequency_response(w).response
        Gm = _refit(data, _perturbed(pu.groups, k, -h), **kw).frequency_response(w).response
        grads.append((Gp - Gm) / (2 * h))
    g = np.stack(grads, axis=-1)                                       # (n_omega, n_y, n_u, n_a)
    M = np.stack([g.real, g.imag], axis=-2)                            # (..., 2, n_a)
    C_fd = M @ res.cov_poles @ np.swapaxes(M, -1, -2)
    C_pole = res.frequency_response(w).cov - res.frequency_response(w, pole_uncertainty=False).cov
    scale = np.max(np.abs(C_fd), axis=(0, -1, -2), keepdims=True)
    assert np.max(np.abs(C_pole - C_fd) / scale) < 1e-4
    # the pole share is not negligible here (otherwise the check above says little)
    assert np.max(np.abs(C_pole)) > 0.1 * np.max(np.abs(res.frequency_response(w).cov))


def test_pole_part_with_prefilter_nuisance_and_feedthrough():
    """The same check with the nuisance columns of a recorded highpass prefilter and a direct term."""
    rng = np.random.default_rng(4)
    u = rng.standard_normal((500, 1))
    data = sysid.highpass(_data(_siso(), u, 1e-6, rng), pole=0.02, zero=0.002, order=2)
    res = sysid.estimate_obf(data, n_poles=2, regularization="none", feedthrough=True)
    assert res.nuisance_params.shape == (1, 2)
    pu = res._pole_unc
    w = np.logspace(-2, 0, 6)
    h = 1e-6
    grads = []
    for k in range(pu.n_params):
        Gp = _refit(data, _perturbed(pu.groups, k, h), feedthrough=True).frequency_response(w).response
        Gm = _refit(data, _perturbed(pu.groups, k, -h), feedthrough=True).frequency_response(w).response
        grads.append((Gp - Gm) / (2 * h))
    g = np.stack(grads, axis=-1)
    M = np.stack([g.real, g.imag], axis=-2)
    C_fd = M @ res.cov_poles @ np.swapaxes(M, -1, -2)
    C_pole = res.frequency_response(w).cov - res.frequency_response(w, pole_uncertainty=False).cov
    assert np.max(np.abs(C_pole - C_fd)) < 1e-4 * np.max(np.abs(C_fd))


def test_pole_covariance_is_the_inverse_information_of_the_projected_cost():
    """cov_poles equals (sum_i J_i' J_i / sigma_i^2)^-1 with J_i the finite-difference Jacobian of output i's
    residual of the fixed-pole least-squares refit (the projected output-error cost)."""
    res, data, kw = _searched_mimo()
    pu = res._pole_unc
    h = 1e-6
    J = []
    for k in range(pu.n_params):
        rp = _refit(data, _perturbed(pu.groups, k, h), **kw).residuals
        rm = _refit(data, _perturbed(pu.groups, k, -h), **kw).residuals
        J.append((rp - rm) / (2 * h))
    J = np.stack(J, axis=-1)                                           # (N, n_y, n_a)
    H = sum(J[:, i].T @ J[:, i] / res.noise_variance[i] for i in range(J.shape[1]))
    dense = np.linalg.inv(H)
    assert np.allclose(res.cov_poles, dense, rtol=1e-3, atol=1e-3 * np.max(np.abs(np.diag(dense))))


def test_pole_uncertainty_argument_is_checked():
    rng = np.random.default_rng(6)
    res = sysid.estimate_obf(_data(_siso(), rng.standard_normal((200, 1)), 0.1, rng), n_poles=2)
    with pytest.raises(TypeError, match="pole_uncertainty must be True or False"):
        res.frequency_response([0.1], pole_uncertainty="yes")


def test_undetermined_pole_directions_get_a_large_finite_variance():
    """A pole coordinate the output does not depend on gets a very large, finite variance (never zero or NaN)."""
    from sysid.estimation._polecov import _inverse_information

    C = _inverse_information(np.diag([4.0, 0.0]))
    assert np.isclose(C[0, 0], 0.25) and np.isfinite(C[1, 1]) and C[1, 1] > 1e10
    H = np.array([[4.0, 1.0], [1.0, 3.0]])
    assert np.allclose(_inverse_information(H), np.linalg.inv(H))


def test_fixed_poles_keep_the_conditional_regions():
    """Poles given by the caller have no pole share: the regions are those of the coefficients alone."""
    rng = np.random.default_rng(5)
    u = rng.standard_normal((300, 1))
    data = _data(_siso(), u, 0.3, rng)
    res = sysid.estimate_obf(data, poles=[0.95, 0.7])
    assert res.cov_poles is None
    w = np.logspace(-2, 0, 5)
    a, b = res.frequency_response(w), res.frequency_response(w, pole_uncertainty=False)
    assert np.array_equal(a.cov, b.cov)


def test_repeated_basis_says_its_regions_are_conditional():
    """Poles searched for one repetition and used in a repeated basis: no pole share, and a note saying so."""
    rng = np.random.default_rng(8)
    u = rng.standard_normal((300, 1))
    res = sysid.estimate_obf(_data(_siso(), u, 0.1, rng), n_poles=1, n_repeat=2)
    assert res.cov_poles is None
    assert any("conditional on the poles" in n for n in res.notes)
    assert "conditional on the poles" in res.summary()


def _coverage(G, n_poles, n_runs, N, rel_noise, seed, w, pole_uncertainty=True):
    """Pointwise coverage over (frequency, element, realisation): of |G| by the magnitude bounds, and of G by the
    ellipse."""
    G_true = sysid._lti.freqresp(G, w)
    rng = np.random.default_rng(seed)
    inside = ellipse = n = 0
    for _ in range(n_runs):
        u = rng.standard_normal((N, G.ninputs))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = sysid.estimate_obf(_data(G, u, rel_noise, rng), n_poles=n_poles)
        fr = res.frequency_response(w, pole_uncertainty=pole_uncertainty)
        inside += int(((np.abs(G_true) >= fr.lower) & (np.abs(G_true) <= fr.upper)).sum())
        ellipse += int(fr.contains(G_true).sum())
        n += G_true.size
    return inside / n, ellipse / n


@pytest.mark.slow
def test_searched_poles_bounds_cover_at_nominal_rate():
    """Monte Carlo with searched poles (default regularised fit): the 95 % magnitude bounds contain the true |G| at
    90-98 % of the (frequency, realisation) pairs, the 95 % ellipses contain G at 88-99 %; conditional on the poles
    (the regions before the pole share was added) the bounds cover below 85 %, the ellipses below 60 %."""
    G = _siso()
    w = np.logspace(-2, np.log10(3.0), 15)
    mag, ell = _coverage(G, 2, 60, 400, 0.3, 21, w)
    assert 0.90 <= mag <= 0.98 and 0.88 <= ell <= 0.99
    mag, ell = _coverage(G, 2, 60, 400, 0.3, 21, w, pole_uncertainty=False)
    assert mag < 0.85 and ell < 0.60


@pytest.mark.slow
def test_searched_poles_bounds_cover_mimo():
    """The same with a 2x2 plant whose inputs have two and three searched poles (conditional on the poles: the
    ellipses cover below 80 %)."""
    G, _, _ = _plant_2x2()
    w = np.logspace(-2, np.log10(3.0), 12)
    mag, ell = _coverage(G, [2, 3], 40, 600, 0.3, 22, w)
    assert 0.90 <= mag <= 0.98 and 0.88 <= ell <= 0.99
    assert _coverage(G, [2, 3], 40, 600, 0.3, 22, w, pole_uncertainty=False)[1] < 0.80
