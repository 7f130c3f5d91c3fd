"""The uncertainty of searched poles and what it adds to the confidence regions of the frequency response
(docs/method.md §4.5).

For a per-input GOBF model whose poles were searched, the estimate is ``(a_hat, theta_hat)`` with ``a`` the
denominator coefficients of the pole groups (per input: complex pairs and pairs of real poles as
``1 + a1 q^-1 + a0 q^-2``, an odd real pole as ``1 + a1 q^-1``) and ``theta`` the linear coefficients.  To first
order in the noise,

    G_hat - G = v' (theta_hat(a) - theta) + (dG/da) (a_hat - a),

where the first term is the coefficient error at the poles (the conditional covariance of §4.5/§6) and ``dG/da`` is
the derivative of the frequency response of the coefficient fit when the poles move.  The two terms are
uncorrelated to first order: the pole error is driven by ``(I - P_Phi) e``, orthogonal to every coefficient
estimate ``M Phi' e`` (least squares or the posterior mean).  The pole covariance is the inverse of the
Gauss-Newton information of the projected output-error cost (its Schur complement after the coefficients),

    Cov(a) = ( sum_i S_i' (I - P_Phi) S_i / sigma_i^2 )^-1,

with ``S_i = d y_hat_i / d a`` taken with the numerator of every input's contribution held fixed (the
parameterisation of the pole search, §5.1; any parameterisation of the same span gives the same projected
derivative).  ``dG/da = dG/da|_numerator - v' (Phi' Phi)^-1 Phi' S_i``: the direct effect of the moved poles on the
response plus the least-squares refit of the coefficients to the changed output.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from ._structure import designs, input_columns, n_basis

__all__ = []


@dataclass(frozen=True)
class PoleUncertainty:
    """Covariance of the searched poles' denominator coefficients and the sensitivity of the coefficient fit to
    them.  ``groups``: per input, the ``z^-1`` denominators ``[1, a1(, a0)]`` of its pole groups (one basis
    repetition); ``cov``: ``(n_a, n_a)`` covariance of all ``a`` (input-major, group by group);
    ``coef_sens``: ``(n_outputs, p_model, n_a)`` derivative of the model coefficients fitted by least squares with
    respect to ``a``."""

    groups: list
    cov: np.ndarray
    coef_sens: np.ndarray

    @property
    def n_params(self) -> int:
        return int(sum(len(d) - 1 for ds in self.groups for d in ds))


def pole_groups(poles) -> list[np.ndarray]:
    """``z^-1`` denominators of the groups of one input's poles: each complex pair, then the real poles paired by
    speed (an odd one alone), the pairing of the pole search (docs/method.md §5.2)."""
    poles = np.asarray(poles, complex)
    out = [np.real(np.poly([p, p.conjugate()])) for p in poles if p.imag > 1e-12 * max(1.0, abs(p))]
    reals = sorted((p.real for p in poles if abs(p.imag) <= 1e-12 * max(1.0, abs(p))), key=abs, reverse=True)
    while len(reals) >= 2:
        a, b = reals.pop(0), reals.pop(0)
        out.append(np.array([1.0, -(a + b), a * b]))
    if reals:
        out.append(np.array([1.0, -reals[0]]))
    return out


def estimate_pole_uncertainty(prob, spec, theta: np.ndarray, sigma2: np.ndarray) -> PoleUncertainty | None:
    """The :class:`PoleUncertainty` of the per-input fit ``(spec, theta)`` on *prob* (one basis repetition, the
    poles at a minimum of the output-error cost) with noise variances *sigma2*.  ``None`` when the model has no
    poles."""
    n_u, n_y = prob.n_inputs, prob.n_outputs
    groups = [pole_groups(p) for p in spec["poles"]]
    n_a = sum(len(d) - 1 for ds in groups for d in ds)
    if n_a == 0:
        return None
    nb = n_basis(spec, n_u)
    p_model = nb + prob.n_feed
    cols_in = input_columns(spec, n_u)
    H = np.zeros((n_a, n_a))
    sens = np.zeros((n_y, p_model, n_a))
    sel = prob.sel
    for g, (idx, Phi) in enumerate(designs(prob, spec)):
        cols = prob.group_columns(g, nb)
        pm = nb + (prob.n_feed if len(cols) == p_model + prob.nuisance.shape[1] and prob.feed else 0)
        Q, R = scipy.linalg.qr(Phi[sel], mode="economic", check_finite=False)
        for i in idx:
            S = _output_derivative(prob, Phi, theta[i, cols], cols_in, groups)[sel]
            QS = Q.T @ S
            Sp = S - Q @ QS                                   # (I - P_Phi) S
            H += Sp.T @ Sp / max(float(sigma2[i]), 1e-300)
            coef = -scipy.linalg.solve_triangular(R, QS)      # least-squares refit of -S: d theta / d a
            sens[i, :pm] = coef[:pm]
    return PoleUncertainty(groups, _inverse_information(H), sens)


def _output_derivative(prob, Phi, theta_g, cols_in, groups):
    """``d y_hat_i / d a`` ``(N_tot, n_a)`` with each input's numerator fixed: for the group ``D_g`` of input ``j``,
    ``d y_hat_i / d a_m = -q^-m (y_hat_ij / D_g)`` (``y_hat_ij``: input ``j``'s part of the basis output,
    dead time included), per experiment from rest."""
    n_a = sum(len(d) - 1 for ds in groups for d in ds)
    S = np.zeros((Phi.shape[0], n_a))
    k = 0
    for j, dens in enumerate(groups):
        yj = Phi[:, cols_in[j]] @ theta_g[cols_in[j]]
        for den in dens:
            for a, b in zip(prob.bounds[:-1], prob.bounds[1:]):
                v = scipy.signal.lfilter([1.0], den, yj[a:b])
                for m in range(1, len(den)):
                    S[a + m:b, k + m - 1] = -v[:b - a - m]
            k += len(den) - 1
    return S


def _inverse_information(H: np.ndarray) -> np.ndarray:
    """``H^-1`` of a positive semi-definite information matrix, computed in the scaling ``diag(H)^-1/2``;
    directions the data do not determine (eigenvalues below 1e-12 of the largest) get the variance of that floor,
    i.e. a very large one, never zero."""
    d = np.sqrt(np.maximum(np.diag(H), 0.0))
    d[d <= 1e-150 * max(float(d.max()), 1e-300)] = 1.0         # a coordinate the output does not depend on
    Hs = H / np.outer(d, d)
    w, V = np.linalg.eigh(0.5 * (Hs + Hs.T))
    w = np.maximum(w, 1e-12 * max(float(w.max()), 1.0))        # the scaled diagonal is 1: w.max() >= 1 unless H = 0
    return (V / w) @ V.T / np.outer(d, d)


def response_gradient(pu: PoleUncertainty, i: int, j: int, v: np.ndarray, z: np.ndarray,
                      g_basis: np.ndarray) -> np.ndarray:
    """``dG_ij / d a`` ``(n_omega, n_a)`` at ``z = e^{j omega dt}``: the moved poles' direct effect on the
    response with input ``j``'s numerator fixed, ``-z^-m G_ij(z) / D_g(z^-1)`` for ``j``'s groups (``G_ij``
    without the direct term, *g_basis*), plus the refit of the coefficients, ``v' d theta / d a`` (*v*: the model
    columns' responses for ``(i, j)``, dead time included)."""
    out = v @ pu.coef_sens[i]
    zi = 1.0 / z
    k = 0
    for jj, dens in enumerate(pu.groups):
        for den in dens:
            if jj == j:
                Dg = np.polyval(den[::-1], zi)
                for m in range(1, len(den)):
                    out[:, k + m - 1] -= zi ** m * g_basis / Dg
            k += len(den) - 1
    return out
