"""Time-domain model invalidation (Poolla et al. 1994) and frequency-dependent uncertainty bounds from data.

What is computed
----------------
The uncertain model is, on the finite record ``t = 0..N-1``,

* output-multiplicative: ``y = (I + W Delta) G u + d`` (the paper's section 4.4), i.e. ``v = Delta z`` with
  ``v = y - G u - d`` and ``z = W G u``;
* additive: ``y = G u + W Delta u + d``, i.e. ``z = W u``;
* input-multiplicative: ``y = G (I + W Delta) u + d``, i.e. ``v = G Delta z`` with ``z = W u``;

with ``Delta`` causal LTI and ``||d||_2 <= alpha`` (the *noise bound*).  Only the first ``N`` Markov parameters
``h_0..h_{N-1}`` of ``Delta`` act on the record, and by the (matrix) Caratheodory-Fejer theorem a causal LTI
``Delta`` with ``||Delta||_inf <= gamma`` and these Markov parameters exists iff the block lower-triangular Toeplitz
matrix ``T_h`` (``N n_out x N n_in``) has ``||T_h||_2 <= gamma`` (Poolla et al. 1994, section III;
``docs/method.md`` §10).  So the smallest consistent level is the convex programme

    gamma_min(alpha) = min_h ||T_h||_2   subject to   ||v - Z h||_2 <= alpha,

with ``Z h`` the convolution of ``h`` with ``z`` (a dense semidefinite programme if posed directly).  Nothing here
inverts a Toeplitz matrix: ``T_z`` of real data is singular to working precision, and ``T_z^{-1} v`` (deconvolution) is
meaningless.

How it is computed (a certified bracket)
----------------------------------------
*Upper bound, exact certificate.*  If ``h`` is extended by a tail ``h_N..h_{K-N}`` and zero-padded to length ``K``,
``T_h`` is the leading ``N x N`` block of the ``K``-periodic block-circulant matrix of the padded sequence (the
zeros in the last ``N-1`` slots make the wrap-around part vanish), and that circulant is block-diagonalised by the
DFT.  Hence ``||T_h||_2 <= max_k sigma_max(H_k)``, ``H = DFT_K(h)``, exactly, and the problem
``min_h max_k sigma_max(H_k)  s.t.  ||v - Z h|| <= alpha`` has every iterate-turned-certificate as an honest
upper bound; as ``K`` grows it converges to ``gamma_min`` (the optimal CF extension is approximated by the tail).
It is solved by ADMM (over-relaxed, residual-balanced penalty; the noise-ball block weighted by 10, and by
100 in a second attempt if the first ends without a certificate) with exact, cheap steps: the prox of ``max_k sigma_max`` clips all singular values of all
DFT blocks at one common level (FFT, ``p x q`` SVDs); the noise step is a projection on a ball; the linear step
solves ``(I + Z^T Z) x = r`` by the Woodbury identity with one Cholesky factor of ``I + Z Z^T`` (``N x N`` for
``v = Delta z``: the rows of ``Delta`` decouple), which is well conditioned because of the identity.  Convolutions
are FFTs, so an iteration costs ``O(N^2)`` (the triangular solves) plus ``O(K log K)``.  The returned certificate
is the Markov sequence ``h`` (and its tail) with the noise ``d = v - Z h``, ``||d|| <= alpha`` checked, and
``gamma_min`` is ``max_k sigma_max(DFT_K(h))`` evaluated afresh from ``h``.  It certifies the Toeplitz norm of
the first ``N`` parameters, hence (Caratheodory-Fejer) the existence of a ``Delta`` with ``||Delta||_inf <=
gamma_min``; the stored sequence read as an FIR filter is not that ``Delta`` (its peak gain between the ``K`` DFT
frequencies is larger: :meth:`ConsistencyCertificate.fir_peak_gain`).

*Lower bound.*  If ``T_h T_z = T_{v-d}`` (``T_z`` the ``N n_z x N`` block Toeplitz matrix of the vector sequence
``z``), then for every ``x in R^N``: ``||T_{v-d} x|| <= ||T_h|| ||T_z x||`` and ``||T_d x|| <= ||T_x|| alpha``, so

    gamma_min >= (||T_v x|| - alpha ||T_x||_2) / ||T_z x||

for any ``x`` (``||T_x||_2`` is bounded by the circulant argument above; for the input-multiplicative form the
bound is divided by a certified bound of ``||T_G||``).  Shifted unit vectors (a time-varying bound, ``docs/method.md``
§10) and a Rayleigh-Ritz search over a small subspace supply ``x``; the best one is kept as the
witness of invalidation for every ``gamma`` below ``gamma_lower``.  This bound is tight when the noise bound is
near the actual noise (synthetic all-pass case: relative gap 2e-3) but can be loose when the bound is well below
it (DaISy dryer at half the residual norm: [0.064, 0.436]); ``gamma_min`` is always the certified value.

References
----------
K. Poolla, P. Khargonekar, A. Tikku, J. Krause, K. Nagpal, "A time-domain approach to model validation",
IEEE TAC 39(5):951-959, 1994.  R. Smith, J. Doyle, "Model validation: a connection between robust control and
identification", IEEE TAC 37(7):942-952, 1992.  S. Boyd et al., "Distributed optimization ... ADMM", Found. Trends
Mach. Learn. 3(1), 2011 (ADMM, residual balancing).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import scipy.fft
import scipy.linalg
import scipy.linalg.lapack
import control

from ._data import as_experiments
from ._errors import SolverError
from ._lti import as_statespace, freqresp, is_discrete, markov_parameters, simulate
from ._util import check_choice, check_finite_array, check_int, check_nonnegative, check_positive

__all__ = ["invalidate", "invalidation_curve", "frequency_bounds", "estimate_noise_bound", "initial_state_fit",
           "InvalidationResult", "InvalidationCurve", "ConsistencyCertificate", "CertifiedExtension",
           "InvalidationWitness",
           "FrequencyBounds"]

_RELAX = 1.6
_BETAS = (10.0, 100.0)
_STRUCTURES = ("output-multiplicative", "additive", "input-multiplicative")


# --------------------------------------------------------------------------------------------------- helpers
def _discretise(model, dt: float, name: str = "model"):
    if not isinstance(model, (control.StateSpace, control.TransferFunction)) and \
            isinstance(getattr(model, "model", None), (control.StateSpace, control.TransferFunction)):
        model = model.model                  # an estimation or reduction result: its model
    if not isinstance(model, (control.StateSpace, control.TransferFunction)):
        raise TypeError(f"{name} must be a python-control StateSpace or TransferFunction, got "
                        f"{type(model).__name__}")
    if is_discrete(model):
        mdt = 1.0 if model.dt is True else float(model.dt)
        if abs(mdt - dt) > 1e-9 * dt:
            raise ValueError(f"{name} has dt = {mdt} s but the data have dt = {dt} s; resample the data or "
                             f"re-discretise the model")
        return as_statespace(model)
    # MIMO transfer matrices are sampled through their state-space realisation (python-control samples only SISO
    # transfer functions)
    return as_statespace(control.sample_system(as_statespace(model), dt, method="zoh"))


def _check_names(model, data) -> None:
    """Named model signals (not python-control's defaults ``u[0]``, ``y[0]``) should be the data's channels."""
    import re
    import warnings

    for kind, mine, theirs in (("inputs", list(model.input_labels), data.inputs),
                               ("outputs", list(model.output_labels), data.outputs)):
        if all(re.fullmatch(r"[uy]\[\d+\]", m) for m in mine):
            continue
        if list(mine) != list(theirs):
            # a warning, not an error: preprocessing may rename channels; the counts are checked strictly
            warnings.warn(f"model {kind} {mine} do not match the data's {kind} {list(theirs)}; channels are paired "
                          f"by position", UserWarning, stacklevel=4)


class _Operator:
    """The linear map ``h -> Z h`` (convolution with z, optionally followed by the block Toeplitz of G)."""

    def __init__(self, z: np.ndarray, p: int, TG: np.ndarray | None):
        self.N, self.q = z.shape
        self.p = p
        self.nfft = scipy.fft.next_fast_len(2 * self.N)
        self.Zf = scipy.fft.rfft(z, self.nfft, axis=0)  # (nf, q)
        self.TG = TG
        self.znorm = float(np.linalg.norm(z))
        N = self.N
        # P = sum_j T_zj T_zj^T  (N x N), dense once
        # (T_z T_z^T)_{a,b} = sum_{k <= min(a,b)} z_{a-k} . z_{b-k}: running sums along the diagonals, O(N^2)
        P = np.empty((N, N))
        for off in range(N):
            run = np.cumsum(np.sum(z[off:] * z[:N - off], axis=1))
            idx = np.arange(N - off)
            P[idx + off, idx] = run
            P[idx, idx + off] = run
        if TG is None:
            M = np.eye(N) + P
        else:
            big = np.kron(P, np.eye(p)) if p > 1 else P  # time-major ordering (t*p + i)
            M = np.eye(TG.shape[0]) + TG @ big @ TG.T
        fac, info = scipy.linalg.lapack.dpotrf(np.asfortranarray(M), lower=1, overwrite_a=1)
        if info != 0:
            raise SolverError(f"Cholesky factorisation of I + Z Z^T failed (LAPACK dpotrf info {info})")
        self.fac = fac

    def conv(self, h: np.ndarray) -> np.ndarray:
        """h (N, p, q) -> w (N, p): w_i = sum_j T_zj h_ij."""
        Hf = scipy.fft.rfft(h, self.nfft, axis=0)
        return scipy.fft.irfft(np.einsum("fq,fpq->fp", self.Zf, Hf), self.nfft, axis=0)[:self.N]

    def conv_t(self, w: np.ndarray) -> np.ndarray:
        """Adjoint of :meth:`conv`: w (N, p) -> (N, p, q)."""
        Wf = scipy.fft.rfft(w, self.nfft, axis=0)
        r = scipy.fft.irfft(np.conj(self.Zf)[:, None, :] * Wf[:, :, None], self.nfft, axis=0)
        return r[:self.N]

    def apply(self, h):
        w = self.conv(h)
        if self.TG is None:
            return w
        return (self.TG @ w.reshape(-1)).reshape(self.N, -1)

    def adjoint(self, y):
        if self.TG is None:
            return self.conv_t(y)
        w = (self.TG.T @ y.reshape(-1)).reshape(self.N, self.p)
        return self.conv_t(w)

    def _msolve(self, y):
        # LAPACK potrs on the Fortran-ordered factor directly (scipy's cho_solve wrapper copied the factor)
        rhs = np.asfortranarray(y if self.TG is None else y.reshape(-1, 1))
        x, info = scipy.linalg.lapack.dpotrs(self.fac, rhs, lower=1)
        if info != 0:
            raise SolverError(f"triangular solve failed (LAPACK dpotrs info {info})")
        return x.reshape(y.shape)

    def solve_normal(self, r):
        """``x = (I + Z^T Z)^{-1} r`` by Woodbury, ``x = r - Z^T y`` with ``y = (I + Z Z^T)^{-1} Z r``; returns
        ``(x, Z x)``, using ``Z x = Z r - (M - I) y = y`` (``M = I + Z Z^T``) to save a convolution."""
        y = self._msolve(self.apply(r))
        return r - self.adjoint(y), y


def _gram2(F):
    """For blocks with min(p, q) == 2: the 2x2 Gram matrices (a, b, d) = ([[a, b], [b*, d]]) and eigenvalues."""
    if F.shape[2] == 2:  # F^H F
        a = np.sum(np.abs(F[:, :, 0]) ** 2, axis=1)
        d = np.sum(np.abs(F[:, :, 1]) ** 2, axis=1)
        b = np.sum(np.conj(F[:, :, 0]) * F[:, :, 1], axis=1)
    else:                # F F^H
        a = np.sum(np.abs(F[:, 0, :]) ** 2, axis=1)
        d = np.sum(np.abs(F[:, 1, :]) ** 2, axis=1)
        b = np.sum(F[:, 0, :] * np.conj(F[:, 1, :]), axis=1)
    root = np.sqrt((a - d) ** 2 + 4 * np.abs(b) ** 2)
    l1 = 0.5 * (a + d + root)
    l2 = np.maximum(0.5 * (a + d - root), 0.0)
    return a, b, d, l1, l2


def _block_sigmas(F) -> np.ndarray:
    """All singular values of the blocks F (n, p, q), shape (n, min(p, q))."""
    p, q = F.shape[1], F.shape[2]
    if p == 1 or q == 1:
        return np.sqrt(np.sum(np.abs(F) ** 2, axis=(1, 2)))[:, None]
    if min(p, q) == 2:
        _, _, _, l1, l2 = _gram2(F)
        return np.sqrt(np.column_stack([l1, l2]))
    return np.linalg.svd(F, compute_uv=False)


def _circ_norm_bound(seq: np.ndarray, n_fft: int) -> float:
    """``max_k sigma_max(DFT(seq)_k)``: an upper bound of the finite-section Toeplitz norm when ``n_fft >= 2N-1``.

    *seq* has shape (L, p, q) with ``L <= n_fft - N + 1``.
    """
    F = scipy.fft.fft(seq, n_fft, axis=0)
    return float(np.max(_block_sigmas(F)[:, 0]))


def _prox_max_sigma(q: np.ndarray, tau: float, K: int):
    """prox of ``tau * max_k sigma_max(F_k)`` (F = fft of *q* along axis 0, metric of the time domain).

    All singular values of all blocks are clipped at the level ``t`` with ``sum (sigma - t)_+ = tau K``
    (the prox of a spectral norm is the identity minus the projection on the nuclear-norm ball; Parseval gives
    the factor ``K``).  2x2 (and 2xq) blocks use the closed-form Gram eigenvalues: ``F <- F f(F^H F)`` with
    ``f(lambda) = min(1, t / sqrt(lambda))`` by Sylvester interpolation.
    """
    F = scipy.fft.fft(q, axis=0)
    p, qq = F.shape[1], F.shape[2]
    t_tau = tau * K  # Parseval: ||F||^2 = K ||q||^2
    sig = _block_sigmas(F)
    srt = np.sort(sig.reshape(-1))[::-1]
    cs = np.cumsum(srt)
    if cs[-1] <= t_tau:
        return np.zeros_like(q), 0.0
    ks = np.arange(1, srt.size + 1)
    ts = (cs - t_tau) / ks
    j = np.nonzero(srt > ts)[0][-1]
    t = max(float(ts[j]), 0.0)
    if p == 1 or qq == 1:
        fac = np.minimum(1.0, t / np.maximum(sig[:, 0], 1e-300))
        Fn = F * fac[:, None, None]
    elif min(p, qq) == 2:
        a, b, d, l1, l2 = _gram2(F)
        s1, s2 = np.sqrt(l1), np.sqrt(l2)
        f1 = np.minimum(1.0, t / np.maximum(s1, 1e-300))
        f2 = np.minimum(1.0, t / np.maximum(s2, 1e-300))
        gap = l1 - l2
        close = gap <= 1e-9 * np.maximum(l1, 1e-300)
        deriv = np.where(s1 > t, -0.5 * t / np.maximum(l1 * s1, 1e-300), 0.0)
        c1 = np.where(close, deriv, (f1 - f2) / np.where(close, 1.0, gap))
        c0 = f1 - c1 * l1
        # g = c0 I + c1 Gram
        g00 = c0 + c1 * a
        g11 = c0 + c1 * d
        g01 = c1 * b
        Fn = np.empty_like(F)
        if qq == 2:   # F g, Gram = F^H F = [[a, b], [b*, d]]
            Fn[:, :, 0] = F[:, :, 0] * g00[:, None] + F[:, :, 1] * np.conj(g01)[:, None]
            Fn[:, :, 1] = F[:, :, 0] * g01[:, None] + F[:, :, 1] * g11[:, None]
        else:         # g F, Gram = F F^H = [[a, b], [b*, d]]
            Fn[:, 0, :] = g00[:, None] * F[:, 0, :] + g01[:, None] * F[:, 1, :]
            Fn[:, 1, :] = np.conj(g01)[:, None] * F[:, 0, :] + g11[:, None] * F[:, 1, :]
    else:
        U, sv, Vh = np.linalg.svd(F, full_matrices=False)
        Fn = np.einsum("kij,kj,kjl->kil", U, np.minimum(sv, t), Vh)
    return scipy.fft.ifft(Fn, axis=0).real, t


# ------------------------------------------------------------------------------------------- extension
def _sqrtm_psd(M):
    """Symmetric square root of a positive semidefinite matrix (eigendecomposition)."""
    lam, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * np.sqrt(np.maximum(lam, 0.0))) @ V.T


def _schur_parameters(c: np.ndarray) -> np.ndarray:
    """Schur parameters ``rho_0..rho_{N-1}`` (p x q, strict contractions) of the first N power-series
    coefficients *c* ``(N, p, q)`` of a contractive analytic matrix function (the matrix Schur algorithm,
    ``S_{k+1} = z^-1 D_{rho*}^-1 (S_k - rho_k)(I - rho_k^T S_k)^-1 D_rho``).  ``ValueError`` when a parameter is
    not a strict contraction: the coefficients admit no extension of norm < 1 (or only at the edge)."""
    import scipy.linalg

    c = np.array(c, dtype=float)
    N, p, q = c.shape
    rhos = np.empty_like(c)
    for k in range(N):
        rho = c[0].copy()
        rhos[k] = rho
        s = np.linalg.norm(rho, 2)
        if not s < 1.0 - 1e-12:
            raise ValueError(f"Schur parameter {k} has norm {s:.12g} >= 1: the Markov parameters admit no extension "
                             f"with ||Delta||_inf below this level")
        if c.shape[0] == 1:
            break
        Dq = _sqrtm_psd(np.eye(q) - rho.T @ rho)          # D_rho
        Dp = _sqrtm_psd(np.eye(p) - rho @ rho.T)          # D_rho*
        M = c.shape[0] - 1
        A = c[1:]                                         # (S - rho) / z
        B = -np.einsum("ij,njk->nik", rho.T, c[:M])      # I - rho^T S, coefficients 0..M-1
        B[0] += np.eye(q)
        B0inv = np.linalg.inv(B[0])
        Bn = np.einsum("nij,jk->nik", B, B0inv)           # B B_0^-1: identity first block
        An = np.einsum("nij,jk->nik", A, B0inv)
        # X Bn = An, Bn block upper-triangular Toeplitz with unit diagonal: a unit lower-triangular solve
        i, j = np.indices((M, M))
        T = np.where((i >= j)[:, :, None, None], np.transpose(Bn, (0, 2, 1))[np.clip(i - j, 0, None)], 0.0)
        T = T.transpose(0, 2, 1, 3).reshape(M * q, M * q)
        rhs = An.transpose(0, 2, 1).reshape(M * q, p)     # rows: X_n^T stacked
        X = scipy.linalg.solve_triangular(T, rhs, lower=True, unit_diagonal=True, check_finite=False)
        X = X.reshape(M, q, p).transpose(0, 2, 1)
        c = np.einsum("ij,njk,kl->nil", np.linalg.inv(Dp), X, Dq)
    return rhos


def _lattice(rhos: np.ndarray, gamma: float, dt):
    """State space of ``gamma * S_0``, ``S_k = rho_k + D_rho_k* (z S_{k+1}) (I + rho_k^T z S_{k+1})^-1 D_rho_k``,
    ``S_N = 0``: a chain of lossless sections (each an LFT of the orthogonal Halmos matrix of ``rho_k``) with
    one delay between neighbours, so ``||S_0||_inf <= 1`` for any strict contractions ``rho_k``.  State
    ``x_k`` = the output of section ``k + 1`` one step earlier."""
    N, p, q = rhos.shape
    n = (N - 1) * p
    A = np.zeros((n, n))
    B = np.zeros((n, q))
    P, Q = np.eye(q), np.zeros((q, n))            # input of section k = P w + Q x
    C = np.zeros((p, n))
    D = rhos[0].copy()
    for k in range(N):
        rho = rhos[k]
        Dq = _sqrtm_psd(np.eye(q) - rho.T @ rho)
        Dp = _sqrtm_psd(np.eye(p) - rho @ rho.T)
        outx = rho @ Q                               # output of section k: rho (P w + Q x) + Dp x_k
        if k < N - 1:
            outx[:, k * p:(k + 1) * p] += Dp
        if k == 0:
            C = outx
        else:
            A[(k - 1) * p:k * p] = outx
            B[(k - 1) * p:k * p] = rho @ P
        # input of section k + 1: D_rho (P w + Q x) - rho^T x_k
        Qn = Dq @ Q
        if k < N - 1:
            Qn[:, k * p:(k + 1) * p] -= rho.T
        P, Q = Dq @ P, Qn
    return control.ss(A, B, gamma * C, gamma * D, dt)


def _lattice_response(rhos: np.ndarray, omega_dt: np.ndarray) -> np.ndarray:
    """``S_0(e^{-j omega dt})`` by the backward recursion of the sections (each maps contractions to
    contractions, so the evaluation is stable); shape ``(n, p, q)``."""
    N, p, q = rhos.shape
    z = np.exp(-1j * omega_dt)[:, None, None]
    S = np.zeros((omega_dt.size, p, q), complex)
    for k in range(N - 1, -1, -1):
        rho = rhos[k]
        Dq = _sqrtm_psd(np.eye(q) - rho.T @ rho)
        Dp = _sqrtm_psd(np.eye(p) - rho @ rho.T)
        Y = z * S
        M = np.eye(q) + np.einsum("ij,njk->nik", rho.T, Y)
        R = np.linalg.solve(M.transpose(0, 2, 1), Y.transpose(0, 2, 1)).transpose(0, 2, 1)   # Y M^-1
        S = rho + np.einsum("ij,njk,kl->nil", Dp, R, Dq)
    return S


# --------------------------------------------------------------------------------------------------- results
@dataclass(frozen=True)
class ConsistencyCertificate:
    """Markov parameters and a noise sequence that reproduce the data, with a certified Toeplitz-norm bound.

    What it proves: the first ``N`` Markov parameters ``h_0..h_{N-1}`` (``markov[:N]``) and the noise ``d``
    reproduce the record, and ``||T_N(h)||_2 <= gamma`` for their ``N x N`` block lower-triangular Toeplitz
    matrix.  By the Caratheodory-Fejer theorem a causal LTI ``Delta`` with ``||Delta||_inf <= gamma`` and these
    first ``N`` Markov parameters therefore exists (docs/method.md §10.1).  It is not that ``Delta``: the stored
    sequence read as an FIR filter (:meth:`fir_peak_gain`) generally has a larger peak gain, because the tail only
    serves the circulant bound of the norm.

    Attributes
    ----------
    markov : ndarray, shape (n_markov, n_out, n_in)
        ``h`` (scaled by the weight shape ``W``): the first ``N`` act on the record; entries from ``N`` on are the
        tail that certifies the norm bound through the block-circulant embedding.
    noise : ndarray, shape (N, n_y)
        ``d = y - G u - (model part of Delta)``; ``||d||_2 = noise_norm <= noise_bound``.
    gamma : float
        Certified ``||T_N(h)||_2 <= gamma`` (block-circulant bound, exact up to rounding): the level at which an
        extension with ``||Delta||_inf <= gamma`` exists.
    """

    markov: np.ndarray
    noise: np.ndarray
    gamma: float
    noise_norm: float
    noise_bound: float
    residual: float  # ||v - Z h - d - free_response|| (rounding only)
    free_response: np.ndarray | None = None   # (N, n_y) the model's free response from an estimated initial state

    def extension(self, dt=True, n_freq: int | None = None) -> "CertifiedExtension":
        """Construct the ``Delta`` whose existence the certificate proves: the central extension of the first
        ``N`` Markov parameters at the level ``gamma`` (matrix Schur algorithm; docs/method.md §10.1), verified
        (its first ``N`` Markov parameters against ``markov[:N]``, its peak gain on *n_freq* frequencies,
        default ``16 N``).  *dt* is the sample time of the state space [s] (``True``: unspecified).  Cost: ``N``
        triangular solves of size up to ``N n_in`` (about 2 s for a 2x2 record of 400 samples) and an
        ``(N - 1) n_out`` state space.

        Raises ``ValueError`` when a Schur parameter is not a strict contraction (possible only when ``gamma``
        equals the Toeplitz norm to rounding)."""
        N = self.noise.shape[0]
        h = np.asarray(self.markov[:N], float)
        if self.gamma <= 0:
            raise ValueError("the certificate has gamma = 0 (Delta = 0): there is nothing to extend")
        rhos = _schur_parameters(h / self.gamma)
        delta = _lattice(rhos, self.gamma, dt)
        nf = 16 * N if n_freq is None else check_int("n_freq", n_freq, minimum=2)
        resp = _lattice_response(rhos, np.linspace(0.0, 2 * np.pi, nf, endpoint=False))
        peak = float(self.gamma * np.max(_block_sigmas(resp)[:, 0]))
        mk = np.empty_like(h)
        A, B, C = np.asarray(delta.A), np.asarray(delta.B), np.asarray(delta.C)
        mk[0] = np.asarray(delta.D)
        x = B.copy()
        for k in range(1, N):
            mk[k] = C @ x
            x = A @ x
        err = float(np.max(np.abs(mk - h)) / max(float(np.max(np.abs(h))), 1e-300))
        return CertifiedExtension(delta=delta, gamma=float(self.gamma), peak_gain=peak, markov_error=err,
                                  schur_max=float(max(np.linalg.norm(r, 2) for r in rhos)), n_markov=N, n_freq=nf)

    def fir_peak_gain(self, n_freq: int | None = None) -> float:
        """Peak gain ``max_omega sigma_max(sum_k h_k e^{-j omega k})`` of the stored sequence read as an FIR filter,
        on ``n_freq`` equally spaced frequencies (default 16 times its length): what the sequence is as a filter,
        which is not the certified extension (class documentation)."""
        L = self.markov.shape[0]
        n = 16 * L if n_freq is None else check_int("n_freq", n_freq, minimum=L)
        return float(np.max(_block_sigmas(scipy.fft.fft(self.markov, n, axis=0))[:, 0]))

    def summary(self) -> str:
        return (f"consistent: the first Markov parameters h (of {self.markov.shape[0]} stored) with Toeplitz norm "
                f"||T_N(h)||_2 <= {self.gamma:.6g} and noise ||d||_2 = {self.noise_norm:.6g} <= "
                f"{self.noise_bound:.6g} reproduce the data (residual {self.residual:.2e}); by Caratheodory-Fejer a "
                f"causal LTI Delta with ||Delta||_inf <= {self.gamma:.6g} and these Markov parameters exists")


@dataclass(frozen=True)
class CertifiedExtension:
    """A causal LTI ``Delta`` built from a :class:`ConsistencyCertificate`: its first ``N`` Markov parameters are
    the certificate's, and ``||Delta||_inf <= gamma`` (the central Caratheodory-Fejer extension, docs/method.md
    §10.1).

    Attributes
    ----------
    delta : control.StateSpace
        Discrete-time, order ``(N - 1) n_out``: a chain of lossless lattice sections (the matrix Schur algorithm)
        terminated by zero, so its norm is at most ``gamma`` for any Schur parameters of norm < 1.
    gamma : float
        The level of the construction (the certificate's ``gamma``).
    peak_gain : float
        ``max sigma_max(Delta(e^{j omega}))`` over *n_freq* equally spaced frequencies, evaluated by the section
        recursion (a check of the bound, which holds by construction).
    markov_error : float
        ``max_k |Delta_k - h_k|`` over the first ``N`` Markov parameters, relative to ``max |h_k|``.
    schur_max : float
        The largest norm of the Schur parameters (below 1; near 1 the level is near the smallest possible).
    """

    delta: object
    gamma: float
    peak_gain: float
    markov_error: float
    schur_max: float
    n_markov: int
    n_freq: int

    @property
    def verified(self) -> bool:
        """``peak_gain <= gamma`` (to rounding) and the Markov parameters agree to 1e-8."""
        return bool(self.peak_gain <= self.gamma * (1 + 1e-9) and self.markov_error <= 1e-8)

    def summary(self) -> str:
        return (f"central extension: order {self.delta.nstates}, ||Delta||_inf <= {self.gamma:.6g} by construction "
                f"(peak {self.peak_gain:.6g} on {self.n_freq} frequencies), first {self.n_markov} Markov parameters "
                f"reproduced to {self.markov_error:.1e} (relative); largest Schur parameter {self.schur_max:.6f}")


@dataclass(frozen=True)
class InvalidationWitness:
    """The violated condition: for every admissible noise, ``||T_{v-d} x|| > gamma ||T_z x||``.

    ``gamma_bound = (||T_v x|| - alpha ||T_x||) / (c_G ||T_z x||)``; any ``gamma < gamma_bound`` is invalidated.
    """

    x: np.ndarray
    gamma_bound: float
    description: str

    def summary(self) -> str:
        return f"invalidated for gamma < {self.gamma_bound:.6g}: {self.description}"


@dataclass(frozen=True)
class InvalidationResult:
    """Result of :func:`invalidate`.

    ``gamma_min`` is a certified upper bound of the smallest uncertainty level not invalidated by the data (the
    certificate reproduces the data at that level) and ``gamma_lower`` a certified lower bound (the witness
    invalidates every smaller level); the true value lies in ``[gamma_lower, gamma_min]``.
    """

    gamma_min: float
    gamma_lower: float
    noise_bound: float
    structure: str
    n_samples: int
    n_fft: int
    iterations: int
    status: str
    certificate_: ConsistencyCertificate = field(repr=False)
    witness_: InvalidationWitness = field(repr=False)
    options: dict = field(repr=False, default_factory=dict)
    x0: str = "zero"
    noise_bound_estimated: bool = False
    notes: list = field(default_factory=list)

    @property
    def gamma_upper(self) -> float:
        return self.gamma_min

    @property
    def gap(self) -> float:
        """Relative width of the bracket, ``(gamma_min - gamma_lower) / gamma_min``."""
        return (self.gamma_min - self.gamma_lower) / self.gamma_min if self.gamma_min > 0 else 0.0

    def consistent(self, gamma) -> bool | None:
        """True if the data are certified consistent with ``||Delta||_inf <= gamma``, False if certified
        invalidated, None when *gamma* falls inside the bracket ``[gamma_lower, gamma_min)``."""
        g = check_nonnegative("gamma", gamma)
        if g >= self.gamma_min:
            return True
        if g < self.gamma_lower:
            return False
        return None

    def certificate(self, gamma=None):
        """The proof behind :meth:`consistent`: a :class:`ConsistencyCertificate` for ``gamma >= gamma_min``
        (default), an :class:`InvalidationWitness` for ``gamma < gamma_lower``; ``ValueError`` in between."""
        if gamma is None:
            return self.certificate_
        verdict = self.consistent(gamma)
        if verdict is True:
            return self.certificate_
        if verdict is False:
            return self.witness_
        raise ValueError(f"gamma = {gamma} lies inside the bracket [{self.gamma_lower:.6g}, {self.gamma_min:.6g});"
                         " rerun invalidate with a smaller tol for a decision")

    def summary(self) -> str:
        lines = [f"Model invalidation (Poolla et al. 1994), {self.structure} uncertainty, N = {self.n_samples}",
                 f"  noise bound ||d||_2 <= {self.noise_bound:.6g}"
                 + (" (estimated from the residual's first differences)" if self.noise_bound_estimated else ""),
                 f"  initial state: {'estimated' if self.x0 == 'estimated' else 'at rest'}",
                 f"  gamma_min = {self.gamma_min:.6g}  (certified: Markov parameters with Toeplitz norm <= gamma_min "
                 "reproduce the data, so a causal LTI Delta with ||Delta||_inf <= gamma_min exists)",
                 f"  lower bound {self.gamma_lower:.6g}  (certified: smaller levels are invalidated); "
                 f"relative gap {self.gap:.2e}",
                 f"  solver: ADMM on the block-circulant embedding, K = {self.n_fft}, {self.iterations} iterations,"
                 f" status {self.status}"]
        return "\n".join(lines + [f"Note: {n}" for n in self.notes])

    def to_dataframe(self) -> pd.DataFrame:
        return pd.DataFrame([{"noise_bound": self.noise_bound, "gamma_min": self.gamma_min,
                              "gamma_lower": self.gamma_lower, "structure": self.structure,
                              "n_samples": self.n_samples, "iterations": self.iterations, "status": self.status}])

    def plot(self, ax=None):
        """Markov parameters of the certifying Delta (first N), one line per element."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        h = self.certificate_.markov[:self.n_samples]
        lines = []
        for i in range(h.shape[1]):
            for j in range(h.shape[2]):
                lines += ax.plot(h[:, i, j], label=f"h[{i + 1},{j + 1}]")
        ax.set_xlabel("lag [samples]")
        ax.set_ylabel("Markov parameter of Delta [abs]")
        ax.set_title(f"certificate, gamma_min = {self.gamma_min:.4g}")
        ax.legend()
        return lines


@dataclass(frozen=True)
class InvalidationCurve:
    """``gamma_min`` (and its certified lower bound) against the noise bound (decreasing in the bound)."""

    noise_bounds: np.ndarray
    gamma_min: np.ndarray
    gamma_lower: np.ndarray
    structure: str

    def to_dataframe(self) -> pd.DataFrame:
        return pd.DataFrame({"noise_bound": self.noise_bounds, "gamma_min": self.gamma_min,
                             "gamma_lower": self.gamma_lower})

    def summary(self) -> str:
        rows = [f"  {a:12.6g}  {g:12.6g}  {lo:12.6g}" for a, g, lo in
                zip(self.noise_bounds, self.gamma_min, self.gamma_lower)]
        return "\n".join([f"gamma_min against the noise bound ({self.structure})",
                          "   noise_bound     gamma_min   gamma_lower"] + rows)

    def plot(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        lines = ax.plot(self.noise_bounds, self.gamma_min, "o-", label="gamma_min (certified upper)")
        lines += ax.plot(self.noise_bounds, self.gamma_lower, "x--", label="certified lower bound")
        ax.set_xlabel("noise bound ||d||_2 [output units]")
        ax.set_ylabel("gamma [abs]")
        ax.legend()
        return lines


# --------------------------------------------------------------------------------------------------- core
_X0 = ("auto", "estimate", "zero")
_REST_LEVEL = 0.99


def initial_state_fit(G, u: np.ndarray, y: np.ndarray, x0: str = "auto", *, forced=None,
                      O=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """The nominal model's forced output ``G u`` and its free response ``O x0`` on a record.

    ``x0="estimate"``: ``x0`` by least squares on ``y - G u`` (``O`` the free-response regressors ``C A^t``);
    ``"zero"``: at rest; ``"auto"``: estimated when the record does not start at rest, i.e. when the reduction of
    the residual sum of squares exceeds the 99 % quantile of ``chi2(n_states)`` times the residual variance (the
    F-type test of a nuisance with ``n_states`` parameters; docs/method.md §10).  Returns ``(yG, y_free, info)``;
    *info* holds ``x0`` ("estimated" or "zero"), ``at_rest`` (the test's verdict, or None when not tested) and the
    statistic.  *forced* (``G u``) and *O* (``(N, n_y, n)``) may be given when already computed."""
    from scipy.stats import chi2

    from .estimation._ssfilter import ss_free

    check_choice("x0", x0, _X0)
    yG = simulate(G, u) if forced is None else forced
    n = int(G.nstates)
    free = np.zeros_like(yG)
    info = {"x0": "zero", "at_rest": None, "statistic": None, "threshold": None}
    if x0 == "zero" or n == 0:
        return yG, free, info
    if O is None:
        O = ss_free(np.asarray(G.A, float), np.asarray(G.C, float), len(u))     # (N, n_y, n)
    r0 = (y - yG).ravel()
    Om = O.reshape(-1, n)
    xh = np.linalg.lstsq(Om, r0, rcond=None)[0]
    fr = (Om @ xh).reshape(yG.shape)
    ss0, ss1 = float(r0 @ r0), float(np.sum((r0 - fr.ravel()) ** 2))
    dof = max(r0.size - n, 1)
    stat = (ss0 - ss1) / max(ss1 / dof, 1e-300)
    thr = float(chi2.ppf(_REST_LEVEL, n))
    info.update(statistic=float(stat), threshold=thr, at_rest=bool(stat <= thr))
    if x0 == "estimate" or stat > thr:
        info["x0"] = "estimated"
        return yG, fr, info
    return yG, free, info


def estimate_noise_bound(model, data, *, x0: str = "auto") -> float:
    """A noise bound ``alpha`` for :func:`invalidate` from the residual of the nominal model: the white-noise level
    of its first differences (model error is smooth at the sample rate, sensor noise is not),
    ``sigma_i = std(diff(r_i)) / sqrt(2)``, ``alpha = sqrt(N sum_i sigma_i^2)`` (docs/method.md §10).  The
    residual is that of the simulation from the initial state *x0* (as in :func:`invalidate`)."""
    exps = as_experiments(data)
    if len(exps) != 1:
        raise ValueError(f"estimate_noise_bound needs one contiguous experiment, got {len(exps)}")
    d = exps[0]
    G = _discretise(model, d.dt)
    y = np.asarray(d.y, float)
    yG, free, _ = initial_state_fit(G, np.asarray(d.u, float), y, x0)
    r = y - yG - free
    sig = np.std(np.diff(r, axis=0), axis=0) / np.sqrt(2.0)
    return float(np.sqrt(r.shape[0] * np.sum(sig ** 2)))


def _noise_arg(noise_bound, model, data, x0):
    if isinstance(noise_bound, str):
        check_choice("noise_bound", noise_bound, ("estimate",))
        return estimate_noise_bound(model, data, x0=x0), True
    return check_nonnegative("noise_bound", noise_bound), False


def _problem(model, data, structure, weight, with_info=False):
    """(v, z, p, TG, cG, N) of the Toeplitz problem for one experiment, the model at rest (and the pieces the
    initial-state handling needs: :func:`_variants`)."""
    exps = as_experiments(data)
    if len(exps) != 1:
        raise ValueError(f"invalidate needs one contiguous experiment, got {len(exps)} (segments of a log with gaps"
                         " count separately); pass one segment, e.g. data.split_segments()[0]")
    d = exps[0]
    structure = check_choice("structure", structure, _STRUCTURES)
    if not isinstance(model, control.LTI) and isinstance(getattr(model, "model", None), control.LTI):
        model = model.model                  # an estimation or reduction result: its model
    G = _discretise(model, d.dt)
    if G.ninputs != d.n_inputs or G.noutputs != d.n_outputs:
        raise ValueError(f"model has {G.ninputs} inputs and {G.noutputs} outputs, but the data have "
                         f"{d.n_inputs} inputs {d.inputs} and {d.n_outputs} outputs {d.outputs}")
    _check_names(model, d)
    u = np.asarray(d.u, float)
    y = np.asarray(d.y, float)
    N = d.n_samples
    yG = simulate(G, u)
    x0_info = {"forced": yG, "G": G, "u": u, "y": y}
    v = y - yG
    W = None
    if weight is not None:
        W = _discretise(weight, d.dt, name="weight")
        if W.ninputs != 1 or W.noutputs != 1:
            raise ValueError(f"weight must be a SISO shape filter W(s), got {W.noutputs}x{W.ninputs}")
        if np.any(np.abs(np.linalg.eigvals(np.asarray(W.A, float))) >= 1) if W.nstates else False:
            raise ValueError("weight must be stable")

    def filt(x):
        if W is None:
            return x
        return np.column_stack([simulate(W, x[:, j])[:, 0] for j in range(x.shape[1])])

    TG = None
    cG = 1.0
    if structure == "output-multiplicative":
        z = filt(yG)
        p = d.n_outputs
    elif structure == "additive":
        z = filt(u)
        p = d.n_outputs
    else:
        z = filt(u)
        p = d.n_inputs
        mk = markov_parameters(G, N)  # (N, ny, nu)
        ny, nu = mk.shape[1:]
        TG = np.zeros((N * ny, N * nu))
        for k in range(N):
            blk = mk[k]
            for t in range(k, N):
                TG[t * ny:(t + 1) * ny, (t - k) * nu:(t - k + 1) * nu] = blk
        cG = _circ_norm_bound(mk, scipy.fft.next_fast_len(2 * N))
    if not np.any(z):
        raise ValueError("the uncertainty input z is identically zero (no excitation): nothing to validate")
    x0_info["filt"] = filt
    if with_info:
        return v, z, p, TG, cG, N, x0_info
    return v, z, p, TG, cG, N


def _lower_bound(v, z, alpha, cG):
    """Certified lower bound and its witness x (see the module docstring)."""
    N = v.shape[0]
    nfft = scipy.fft.next_fast_len(2 * N)
    # shifted unit vectors: ||T_v e_j|| = ||v[:N-j]||, ||T_x|| = 1
    ev = np.sqrt(np.cumsum(np.sum(v ** 2, axis=1)))
    ez = np.sqrt(np.cumsum(np.sum(z ** 2, axis=1)))
    ok = ez > 0
    lb = np.full(N, -np.inf)
    lb[ok] = (ev[ok] - alpha) / (cG * ez[ok])
    k = int(np.argmax(lb))
    best, x_best = float(lb[k]), np.eye(N)[N - 1 - k]
    desc = f"x = unit vector at lag {N - 1 - k} (truncation to the first {k + 1} samples)"
    # Rayleigh-Ritz on span{e_0..e_m}: maximise ||T_v x||^2 / ||T_z x||^2, then apply the noise correction
    m = min(N, 24)
    Tv = np.stack([np.roll(v, j, axis=0) * (np.arange(N) >= j)[:, None] for j in range(m)], axis=-1)
    Tz = np.stack([np.roll(z, j, axis=0) * (np.arange(N) >= j)[:, None] for j in range(m)], axis=-1)
    A = np.einsum("tcj,tck->jk", Tv, Tv)
    B = np.einsum("tcj,tck->jk", Tz, Tz)
    try:
        w, V = scipy.linalg.eigh(A, B + 1e-14 * np.trace(B) * np.eye(m))
        for col in V.T[::-1][:4]:
            x = np.zeros(N)
            x[:m] = col
            tv = np.linalg.norm(np.einsum("tcj,j->tc", Tv, col))
            tz = np.linalg.norm(np.einsum("tcj,j->tc", Tz, col))
            tx = float(np.max(np.abs(scipy.fft.fft(x, nfft))))
            val = (tv - alpha * tx) / (cG * tz) if tz > 0 else -np.inf
            if val > best:
                best, x_best = float(val), x
                desc = f"x supported on the first {m} lags (Rayleigh-Ritz)"
    except (np.linalg.LinAlgError, ValueError):
        pass
    return max(best, 0.0), InvalidationWitness(x=x_best, gamma_bound=max(best, 0.0), description=desc)


def _off(r: np.ndarray, Q) -> np.ndarray:
    """The part of *r* ``(N, p)`` orthogonal to the columns of *Q* ``(N p, n)`` (orthonormal); *r* when ``Q`` is
    None."""
    if Q is None:
        return r
    f = r.ravel()
    return (f - Q @ (Q.T @ f)).reshape(r.shape)


def _admm(op: _Operator, v, alpha, K, max_iter, tol, state=None, beta_=1.0, Q=None):
    """min_h max_k sigma_max(DFT_K h) s.t. ||P (v - Z h)|| <= alpha (scaled units), ``P`` the projection off the
    columns of *Q* (a free initial response; identity without); returns (x, iters, state)."""
    N, p, q = op.N, op.p, op.q
    L = K - N + 1
    margin = 1e-4
    alpha_run = alpha * (1 - margin)
    if state is None:
        g = np.zeros((K, p, q))
        d = np.zeros_like(v)
        u1 = np.zeros((K, p, q))
        u2 = np.zeros_like(v)
        rho = 1.0 / max(np.linalg.norm(v), 1e-300)
    else:
        g, d, u1, u2, rho = state
    x = np.zeros((L, p, q))
    last = np.inf
    g_triv = np.linalg.norm(v) / max(op.znorm, 1e-300)
    it = 0
    for it in range(1, max_iter + 1):
        w = g - u1
        x = w[:L].copy()
        x[:N], Zx = op.solve_normal(w[:N] + op.adjoint(v - d - u2))
        Ex = np.zeros((K, p, q))
        Ex[:L] = x
        g_old = g
        d_old = d
        Exh = _RELAX * Ex + (1 - _RELAX) * g_old          # over-relaxation (Boyd et al. 2011, §3.4.3)
        Zxh = _RELAX * Zx + (1 - _RELAX) * (v - d_old)
        g, _ = _prox_max_sigma(Exh + u1, 1.0 / rho, K)
        r = v - Zxh - u2
        rp = _off(r, Q)
        nr = np.linalg.norm(rp)
        # projection on {Q c + e : ||e|| <= alpha}: the free-response part is kept, the rest clipped to the ball
        d = r if nr <= alpha_run else r - rp * (1.0 - alpha_run / nr)
        u1 += Exh - g
        u2 += Zxh + d - v
        r1 = Ex - g
        r2 = Zx + d - v
        if it % 10 == 0:
            pri = math.sqrt(np.sum(r1 ** 2) + np.sum(r2 ** 2))
            dua = rho * math.sqrt(np.sum((g - g_old) ** 2) + np.sum((d - d_old) ** 2))
            scale = max(np.linalg.norm(Ex), np.linalg.norm(v) / beta_, 1e-300)
            gscale = max(last if np.isfinite(last) else 0.0, 1e-3 * g_triv)
            if pri > 10 * dua:
                rho *= 2.0
                u1 /= 2.0
                u2 /= 2.0
            elif dua > 10 * pri:
                rho /= 2.0
                u1 *= 2.0
                u2 *= 2.0
            if it % 50 == 0:
                gam = _circ_norm_bound(Ex, K)
                feas = np.linalg.norm(_off(v - Zx, Q)) <= alpha * (1 + 1e-12) + 1e-13 * np.linalg.norm(v)
                settled = pri < tol * scale and dua < tol * scale and abs(gam - last) <= tol * gscale
                if settled and feas:
                    break
                if settled and margin < 0.05:
                    # converged to the tolerance but the noise is just outside the ball: aim a little inside
                    margin = min(4.0 * margin, 0.05)
                    alpha_run = alpha * (1 - margin)
                last = gam
    return x, it, (g, d, u1, u2, rho)


def _solve(v, z, p, TG, cG, alpha, *, n_fft, tol, max_iter, state=None, Q=None):
    """ADMM with the data-fit block weighted by beta = 10, then (if that run ends without a certificate) 100.

    ``||Z|| <= 1`` after dividing z by ``c``; multiplying z, v and alpha by beta leaves the problem and h
    unchanged but weights the noise-ball constraint more: 10 gives the most accurate gamma at a noise bound near
    the true noise level; 100 reaches a certificate far sooner when the bound is below it (harder problems).
    Each attempt gets half of *max_iter*.
    """
    N = v.shape[0]
    cz = float(np.sqrt(np.max(np.sum(np.abs(scipy.fft.fft(z, scipy.fft.next_fast_len(2 * N), axis=0)) ** 2,
                                      axis=1))))
    c = cz * cG
    K = n_fft if n_fft is not None else scipy.fft.next_fast_len(4 * N)
    if K < 2 * N - 1:
        raise ValueError(f"n_fft must be >= 2 N - 1 = {2 * N - 1}, got {K}")
    TGs = None if TG is None else TG / cG
    vnorm = float(np.linalg.norm(v))
    total = 0
    dnorm = np.inf
    status = "max_iter"
    for attempt, beta in enumerate(_BETAS):
        budget = max(1, max_iter // len(_BETAS)) if attempt < len(_BETAS) - 1 else max(1, max_iter - total)
        op = _Operator(z * (beta / cz), p, TGs)
        st = state[1] if (state is not None and state[0] == beta) else None
        x, iters, st = _admm(op, v * beta, alpha * beta, K, budget, tol, st, beta, Q)
        total += iters
        dres = _off(v - op.apply(x[:N]) / beta, Q)          # the noise (without the free initial response)
        dnorm = float(np.linalg.norm(dres))
        status = "converged" if iters < budget else "max_iter"
        if dnorm <= alpha * (1 + 1e-9) + 1e-12 * vnorm:
            gam = _circ_norm_bound(x, K) / c
            free = v - op.apply(x[:N]) / beta - dres          # in the span of Q (zero without)
            cert = ConsistencyCertificate(markov=x / c, noise=dres, gamma=gam, noise_norm=dnorm, noise_bound=alpha,
                                          residual=float(np.linalg.norm(v - op.apply(x[:N]) / beta - dres - free)),
                                          free_response=free if Q is not None else None)
            return gam, cert, total, f"{status} (beta {beta:g})", K, (beta, st)
    raise SolverError(f"ADMM did not reach a certificate within max_iter = {max_iter} iterations: noise needed "
                      f"{dnorm:.6g} > noise bound {alpha:.6g} (status {status}); raise max_iter, or the noise "
                      f"bound (a bound far below the actual noise asks for deconvolution)")


def invalidate(model, data, *, structure: str = "output-multiplicative", weight=None, noise_bound="estimate",
               x0: str = "auto", tol: float = 1e-4, max_iter: int = 20000,
               n_fft: int | None = None) -> InvalidationResult:
    """Smallest uncertainty level at which the data do not invalidate the model (Poolla et al. 1994).

    Parameters
    ----------
    model : control.StateSpace or control.TransferFunction
        Nominal model ``G`` (sampled at ``data.dt``, or continuous: then discretised with a zero-order hold).
    data : IOData
        One experiment, in the same (deviation, scaled) units as the model.
    structure : {"output-multiplicative", "additive", "input-multiplicative"}
        ``y = (I + W Delta) G u + d``, ``y = G u + W Delta u + d`` or ``y = G (I + W Delta) u + d``.
    weight : SISO LTI, optional
        Shape ``W`` of the uncertainty (stable); ``gamma_min |W(j omega)|`` is then the frequency-dependent
        bound.  Default: constant 1.
    noise_bound : float or "estimate"
        ``alpha >= 0`` with ``||d||_2 <= alpha`` over the whole record (output units).  ``"estimate"`` (default):
        the white-noise level of the nominal model's residual (:func:`estimate_noise_bound`); the value used is
        the result's ``noise_bound`` (``noise_bound_estimated`` says which).
    x0 : {"auto", "estimate", "zero"}
        Initial state of the nominal model: estimated by least squares (its free response becomes part of the
        nominal output), at rest, or (``"auto"``, default) estimated when a test says the record does not start at
        rest (:func:`initial_state_fit`); the result's ``x0`` and ``notes`` say what was done.
    tol : float
        Relative stopping tolerance of the ADMM iteration.
    max_iter : int
        Iteration limit; a run that ends without a certificate raises :class:`SolverError`.
    n_fft : int, optional
        Length ``K >= 2N-1`` of the circulant embedding (default ``4 N``, rounded to a fast FFT length).

    Returns
    -------
    InvalidationResult
        ``gamma_min`` (certified upper bound), ``gamma_lower`` (certified lower bound), :meth:`consistent`,
        :meth:`certificate`, :meth:`summary`, :meth:`to_dataframe`.

    Notes
    -----
    See the module docstring for what is computed and why the bracket is certified.  Measured on a
    synthetic case (all-pass Delta of gain 0.3, GBN input, ||d|| = 1e-3 ||y||): N = 60, dense cvxpy SDP
    0.299320; here 0.299421 at the default ``tol = 1e-4`` (3.4e-4 relative) and 0.299332 at ``tol = 1e-5``
    (4e-5); N = 1000: ``[gamma_lower, gamma_min] = [0.29873, 0.29938]``.  A 2x2 record of N = 3000 takes about
    16 s and 0.5 GB (``scripts/bench/invalidation.py``).

    ``noise_bound = 0`` asks for exact deconvolution of measured data, which is ill-posed (``docs/method.md`` §10); the
    iteration then usually ends without a certificate and raises :class:`SolverError`.  Use a positive bound, and
    :func:`invalidation_curve` to see how ``gamma_min`` depends on it.

    References
    ----------
    Poolla et al., IEEE TAC 39(5):951-959, 1994, Lemma 2 and Theorem 3; ``docs/method.md`` §10.
    """
    check_choice("x0", x0, _X0)
    alpha, estimated = _noise_arg(noise_bound, model, data, x0)
    check_positive("tol", tol)
    max_iter = check_int("max_iter", max_iter, minimum=1)
    if n_fft is not None:
        n_fft = check_int("n_fft", n_fft, minimum=2)
    runs, err = [], None
    for kind, v, z, Q, N, info in _variants(model, data, structure, weight, x0):
        try:
            runs.append((kind, v, z, Q) + _solve(v, z, info["p"], info["TG"], info["cG"], alpha, n_fft=n_fft,
                                                 tol=tol, max_iter=max_iter, Q=Q))
            break                   # the first variant with a certificate
        except SolverError as exc:
            err = err or exc
    rest = info["rest"]
    cG = info["cG"]
    if not runs:
        raise err
    kind, vb, zb, Qb, gam, cert, iters, status, K, _ = min(runs, key=lambda r: r[4])
    # lower bound: for the free response the certificate found (conditional on it when estimated)
    lo, wit = _lower_bound(vb - (cert.free_response if cert.free_response is not None else 0.0), zb, alpha, cG)
    lo = min(lo, gam)
    return InvalidationResult(gamma_min=gam, gamma_lower=lo, noise_bound=alpha, structure=structure, n_samples=N,
                              n_fft=K, iterations=sum(r[6] for r in runs), status=status, certificate_=cert,
                              witness_=wit, options=dict(tol=tol, max_iter=max_iter, n_fft=K), x0=kind,
                              noise_bound_estimated=estimated, notes=_x0_notes(x0, rest, kind))


def _variants(model, data, structure, weight, x0):
    """The problems to solve for the initial-state option *x0*, in the order to try them: with ``"estimate"``, or
    ``"auto"`` on a record that does not start at rest, first the problem with the model's free response admitted
    beside the noise (``Q`` its basis) and, for the output-multiplicative structure, the uncertainty acting on the
    free response found (:func:`_free_response_estimate`); then the model at rest (one admissible initial state).
    Yields ``(kind, v, z, Q, N, info)``."""
    from .estimation._ssfilter import ss_free

    check_choice("x0", x0, _X0)
    v, z, p, TG, cG, N, info = _problem(model, data, structure, weight, with_info=True)
    info.update(p=p, TG=TG, cG=cG)
    G = info["G"]
    O = ss_free(np.asarray(G.A, float), np.asarray(G.C, float), N) if x0 != "zero" and G.nstates else None
    rest = initial_state_fit(G, info["u"], info["y"], x0, forced=info["forced"], O=O)[2]
    info["rest"] = rest
    if rest["x0"] == "estimated":
        zk = z
        Q = _free_basis(O)
        if structure == "output-multiplicative":
            info["free"] = _free_response_estimate(info, v, z, O)
            zk = z + info["filt"](info["free"])
        else:                        # Delta does not act on the free response: least squares on v is unbiased
            info["free"] = (Q @ (Q.T @ v.ravel())).reshape(v.shape)
        yield "estimated", v, zk, Q, N, info
    # at rest: the only variant for a record at rest, the fall-back otherwise (one admissible initial state)
    yield "zero", v, z, None, N, info


def _conv(h: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Causal convolution of the Markov sequence *h* ``(N_h, p, q)`` with the signal *x* ``(N, q)``: ``(N, p)``."""
    N = x.shape[0]
    nfft = scipy.fft.next_fast_len(2 * N)
    Hf = scipy.fft.rfft(h[:N], nfft, axis=0)
    Xf = scipy.fft.rfft(x, nfft, axis=0)
    return scipy.fft.irfft(np.einsum("fpq,fq->fp", Hf, Xf), nfft, axis=0)[:N]


_X0_PASSES = 10


def _lagged(x: np.ndarray, L: int) -> np.ndarray:
    """``(N, L q)`` regressors ``x(t - k)``, ``k = 0..L-1`` (zero before the record), input-major."""
    N, q = x.shape
    out = np.zeros((N, L * q))
    for j in range(q):
        for k in range(L):
            out[k:, j * L + k] = x[:N - k, j]
    return out


def _free_response_estimate(info, v, z, O):
    """The nominal model's free response ``O x0`` for the output-multiplicative structure, where the uncertainty
    also acts on it (``v = Delta (z + W O x0) + O x0 + d``, bilinear in ``Delta`` and ``x0``): ``Delta`` is
    approximated by a FIR filter of ``L = min(30, N / 10)`` taps for this purpose only, and the two are found by
    alternating least squares (``Delta`` for fixed ``x0``, then ``x0`` for fixed ``Delta``), from the
    least-squares ``x0`` of the nominal model.  *O*: the free-response regressors ``(N, n_y, n)``."""
    N, n_y, n = O.shape
    L = int(max(1, min(30, N // 10)))
    Om = O.reshape(-1, n)
    x = np.linalg.lstsq(Om, v.ravel(), rcond=None)[0]
    filt = info["filt"]
    WO = [filt(O[:, :, j]) for j in range(n)]
    Xz = _lagged(z, L)
    XO = [_lagged(w, L) for w in WO]
    for _ in range(_X0_PASSES):
        free = (Om @ x).reshape(v.shape)
        Phi = Xz + sum(XO[j] * x[j] for j in range(n))              # regressors of Delta on z + W O x0
        H = np.linalg.lstsq(Phi, v - free, rcond=None)[0]            # (L q, n_y): output i <- lagged inputs
        # x0 for that Delta: v - Delta z = (O + Delta W O) x0
        r = v - Xz @ H
        M = np.stack([O[:, :, j] + XO[j] @ H for j in range(n)], axis=2).reshape(-1, n)
        x_new = np.linalg.lstsq(M, r.ravel(), rcond=None)[0]
        if np.allclose(x_new, x, rtol=1e-6, atol=1e-12):
            x = x_new
            break
        x = x_new
    return (Om @ x).reshape(v.shape)


def _free_basis(O: np.ndarray) -> np.ndarray:
    """Orthonormal basis ``(N n_y, r)`` of the nominal model's free responses ``C A^t x0`` (*O*: ``(N, n_y, n)``)."""
    U, sv, _ = np.linalg.svd(O.reshape(-1, O.shape[2]), full_matrices=False)
    keep = sv > 1e-10 * max(sv[0], 1e-300) if sv.size else np.zeros(0, bool)
    return U[:, keep]


def _x0_notes(x0, info, kind) -> list[str]:
    if kind == "zero" and info["x0"] == "estimated":
        return ["the record was tested as not starting at rest, but with the model's free response admitted no "
                "certificate was found: the at-rest value is reported"]
    if kind == "estimated":
        why = (f"the record does not start at rest (the initial-state response explains {info['statistic']:.3g} "
               f"residual variances, above the 99 % level {info['threshold']:.3g}); " if x0 == "auto" else "")
        return [why + "the model's free response from an unknown initial state was admitted beside the noise "
                "(x0='estimate'); the lower bound holds for the free response the certificate found"]
    return []


def invalidation_curve(model, data, noise_bounds, *, structure: str = "output-multiplicative", weight=None,
                       x0: str = "auto", tol: float = 1e-4, max_iter: int = 20000,
                       n_fft: int | None = None) -> InvalidationCurve:
    """``gamma_min`` against the noise bound: report the curve, pick alpha from a noise estimate (``docs/method.md``
    §10; :func:`estimate_noise_bound`).  *x0* as in :func:`invalidate`.

    The runs are warm-started from one another, from the largest bound down.
    """
    a = check_finite_array("noise_bounds", noise_bounds, ndim=1)
    if a.size == 0 or np.any(a < 0):
        raise ValueError(f"noise_bounds must be a non-empty list of numbers >= 0, got {noise_bounds!r}")
    order = np.argsort(a)[::-1]
    gam = np.full(a.size, np.inf)
    low = np.full(a.size, np.inf)
    err = None
    # every admissible initial-state variant (:func:`_variants`); per bound the smallest certified gamma_min
    for kind, v, z, Q, N, info in _variants(model, data, structure, weight, x0):
        state = None
        for i in order:
            try:
                g, cert, _, _, _, state = _solve(v, z, info["p"], info["TG"], info["cG"], float(a[i]), n_fft=n_fft,
                                                 tol=tol, max_iter=max_iter, state=state, Q=Q)
            except SolverError as exc:
                err = err or exc
                state = None
                continue
            if not np.isfinite(gam[i]):        # the first variant with a certificate at this bound
                gam[i] = g
                fr = cert.free_response if cert.free_response is not None else 0.0
                low[i] = min(_lower_bound(v - fr, z, float(a[i]), info["cG"])[0], g)
    if not np.all(np.isfinite(gam)):
        raise err
    return InvalidationCurve(noise_bounds=a, gamma_min=gam, gamma_lower=low, structure=structure)


# --------------------------------------------------------------------------------------------------- frequency
@dataclass(frozen=True)
class FrequencyBounds:
    """A frequency-dependent uncertainty bound ``l(omega)`` from data or from confidence regions.

    ``bound`` is NaN where the method has no information (e.g. below the record's lowest DFT bin).
    """

    omega: np.ndarray
    bound: np.ndarray
    method: str
    structure: str
    noise_bound: float
    details: pd.DataFrame = field(repr=False)

    def summary(self) -> str:
        ok = np.isfinite(self.bound)
        rng_ = (f"{np.nanmin(self.bound):.4g}..{np.nanmax(self.bound):.4g}" if ok.any() else "no information")
        return (f"frequency-dependent {self.structure} bound ({self.method}), {ok.sum()}/{self.omega.size} "
                f"frequencies with information, l(omega) in {rng_}, noise bound {self.noise_bound:.4g}")

    def to_dataframe(self) -> pd.DataFrame:
        return pd.DataFrame({"omega": self.omega, "bound": self.bound})

    def plot(self, ax=None):
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots()
        lines = ax.loglog(self.omega, self.bound, "o-", ms=3, label=f"l(omega), {self.method}")
        ax.set_xlabel("frequency [rad/s]")
        ax.set_ylabel(f"{self.structure} bound [{'abs' if self.structure == 'additive' else '-'}]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        return lines


def _band_edges(omega):
    lw = np.log(omega)
    mid = 0.5 * (lw[1:] + lw[:-1])
    edges = np.concatenate([[lw[0] - (mid[0] - lw[0]) if omega.size > 1 else lw[0] - 0.5], mid,
                            [lw[-1] + (lw[-1] - mid[-1]) if omega.size > 1 else lw[-1] + 0.5]])
    return np.exp(edges)


def frequency_bounds(model, data=None, *, omega=None, method: str = "smith-doyle",
                     structure: str = "output-multiplicative", noise_bound=0.0, estimate=None, level: float = 0.95,
                     n_bands: int = 6, x0: str = "auto", tol: float = 1e-4,
                     max_iter: int = 20000) -> FrequencyBounds:
    """Frequency-dependent uncertainty bound from the data, or from the estimator's confidence regions.

    Parameters
    ----------
    model : LTI
        Nominal model (sampled at ``data.dt`` or continuous).  With ``method="confidence"`` it may be None when
        *estimate* is given (its own response is then the nominal one).
    data : IOData
        One experiment (not used by ``"confidence"``).
    omega : array_like, optional
        Frequencies [rad/s] of the result (default: 40 log-spaced points up to 0.8 Nyquist).
    method : {"smith-doyle", "bands", "confidence"}
        * ``"smith-doyle"`` (Smith & Doyle 1992): Hann-windowed DFTs ``Y_k, U_k``; per bin the smallest
          ``||Delta_k||`` with ``Y_k - G_k U_k - D_k = Delta_k Z_k`` (``Z_k = G_k U_k`` output-multiplicative,
          ``U_k`` additive), i.e. ``max(0, ||V_k|| - alpha_k) / ||Z_k||`` (minimum-norm rank-one ``Delta_k``
          for one experiment); ``alpha_k = noise_bound * sqrt(sum w_t^2 / N)`` is the per-bin magnitude of white
          noise with ``||d||_2 = noise_bound``.  The bound at ``omega_b`` is the largest bin value in the band
          around it.  Ignores causality and leakage (``docs/method.md`` §10), so it is an estimate, not a certificate.
        * ``"bands"``: band-wise Poolla invalidation: ``v`` and ``z`` pass through the same causal Butterworth
          band-pass ``F_b`` (which commutes with LTI ``Delta``; ``||F_b d|| <= ||d||``) and ``gamma_b`` is the
          certified ``gamma_min`` of the filtered record, at the band centres (*n_bands* bands).
        * ``"confidence"``: from ``estimate.frequency_response(omega, level=level)`` (the GOBF result's
          covariance of ``(Re G_ij, Im G_ij)``): radius ``r_ij = q sqrt(lambda_max(cov_ij))`` per element
          (``q`` the ``chi2(2)`` quantile at *level*), ``l = ||R||_F / sigma_min(G)`` (output-multiplicative)
          or ``||R||_F`` (additive).
    noise_bound : float or "estimate"
        ``||d||_2`` over the record (>= 0; ``"estimate"``: :func:`estimate_noise_bound`).  Default 0.
    x0 : {"auto", "estimate", "zero"}
        Initial state of the nominal model on the record, as in :func:`invalidate`.
    """
    method = check_choice("method", method, ("smith-doyle", "bands", "confidence"))
    structure = check_choice("structure", structure, ("output-multiplicative", "additive"))
    check_choice("x0", x0, _X0)
    if method == "confidence":
        alpha = check_nonnegative("noise_bound", noise_bound) if not isinstance(noise_bound, str) else 0.0
    else:
        if data is None:
            raise ValueError(f"method={method!r} needs data")
        alpha, _ = _noise_arg(noise_bound, model, data, x0)
    if method == "confidence":
        if estimate is None or not hasattr(estimate, "frequency_response"):
            raise ValueError("method='confidence' needs estimate=<estimation result with .frequency_response(omega)>")
        if omega is None:
            raise ValueError("method='confidence' needs omega")
        w = check_finite_array("omega", omega, ndim=1)
        fr = estimate.frequency_response(w, level=level)
        Gr = np.asarray(fr.response)
        cov = np.asarray(fr.cov)
        from scipy.stats import chi2

        q = math.sqrt(chi2.ppf(level, 2))
        lam = np.linalg.eigvalsh(cov)[..., -1]
        R = q * np.sqrt(np.maximum(lam, 0.0))
        Rn = np.sqrt(np.sum(R ** 2, axis=(1, 2)))
        if model is not None:
            Gr = freqresp(model, w)
        if structure == "output-multiplicative":
            smin = np.linalg.svd(Gr, compute_uv=False)[:, -1]
            b = Rn / np.maximum(smin, 1e-300)
        else:
            b = Rn
        return FrequencyBounds(omega=w, bound=b, method=method, structure=structure, noise_bound=alpha,
                               details=pd.DataFrame({"omega": w, "radius_F": Rn}))
    # the first variant: with the free response when the record does not start at rest (an estimate either way)
    kind, v, z, _, N, info = next(_variants(model, data, structure, None, x0))
    p = info["p"]
    if kind == "estimated":
        v = v - info["free"]
    exp0 = as_experiments(data)[0]
    dt = exp0.dt
    nyq = math.pi / dt
    wlow = 2 * math.pi / (N * dt)
    if omega is None:
        w = np.logspace(math.log10(2 * wlow), math.log10(0.8 * nyq), 40)
    else:
        w = check_finite_array("omega", omega, ndim=1)
        if np.any(w <= 0):
            raise ValueError("omega must be > 0 rad/s")
    if method == "smith-doyle":
        win = np.hanning(N)
        V = np.fft.rfft(v * win[:, None], axis=0)
        Z = np.fft.rfft(z * win[:, None], axis=0)
        wk = 2 * math.pi * np.fft.rfftfreq(N, dt)
        ak = alpha * math.sqrt(np.sum(win ** 2) / N)
        nz = np.linalg.norm(Z, axis=1)
        gk = np.where(nz > 0, np.maximum(np.linalg.norm(V, axis=1) - ak, 0.0) / np.maximum(nz, 1e-300), np.nan)
        edges = _band_edges(w)
        b = np.full(w.size, np.nan)
        for i in range(w.size):
            sel = (wk >= edges[i]) & (wk < edges[i + 1]) & (wk > 0) & np.isfinite(gk)
            if sel.any():
                b[i] = np.max(gk[sel])
        return FrequencyBounds(omega=w, bound=b, method=method, structure=structure, noise_bound=alpha,
                               details=pd.DataFrame({"omega_bin": wk, "gamma_bin": gk}))
    import scipy.signal

    n_bands = check_int("n_bands", n_bands, minimum=1)
    e = np.geomspace(2 * wlow, 0.9 * nyq, n_bands + 1)
    centres = np.sqrt(e[:-1] * e[1:])
    gam = np.empty(n_bands)
    low = np.empty(n_bands)
    for b_ in range(n_bands):
        sos = scipy.signal.butter(2, [e[b_], e[b_ + 1]], btype="bandpass", output="sos", fs=2 * math.pi / dt)
        vb = scipy.signal.sosfilt(sos, v, axis=0)
        zb = scipy.signal.sosfilt(sos, z, axis=0)
        gam[b_] = _solve(vb, zb, p, None, 1.0, alpha, n_fft=None, tol=tol, max_iter=max_iter)[0]
        low[b_] = min(_lower_bound(vb, zb, alpha, 1.0)[0], gam[b_])
    b = np.interp(np.log(w), np.log(centres), gam)
    return FrequencyBounds(omega=w, bound=b, method=method, structure=structure, noise_bound=alpha,
                           details=pd.DataFrame({"band_low": e[:-1], "band_high": e[1:], "centre": centres,
                                                 "gamma_min": gam, "gamma_lower": low}))
