"""The two GOBF model structures and everything that depends on them (docs/method.md §4, §5).

* ``per_input``: each input ``j`` drives its own orthonormal basis ``V_j(q)`` (a cascade of balanced all-pass
  sections of that input's poles); output ``i`` is ``sum_j L_ij^T V_j(q) u_j(t - d_ij)``.  A ``3 x 3`` plant with
  ``n`` poles per input has ``3 n`` states.
* ``shared``: one multi-input basis generator ``x(t+1) = A x(t) + B u(t)`` in input-normal form
  (``A A^T + B B^T = I``: the rows of ``(zI - A)^-1 B`` are orthonormal basis functions for the vector input;
  Heuberger, Van den Hof and Bosgra 1995) whose state all inputs share; output ``i`` is ``C_i x(t)``.  ``n`` poles
  are ``n`` states: the structure of a state-space model with its ``A, B`` fixed and ``C`` (and ``D``) estimated.

Both may add a direct feedthrough ``D`` (one coefficient per output and input, delayed like that input's basis).
A structure is described by a small dict ``spec`` (kept in the result): ``{"kind": "per_input", "poles": [...]}``
(the poles of each input, repetitions included) or ``{"kind": "shared", "A": ..., "B": ...}``.
"""
from __future__ import annotations

import control
import numpy as np
import scipy.linalg

from ._basis import _cascade_ss, _channel_regressors, _sections
from ._lsq import _Problem, _base_regressors, _design, _shift
from ._ssfilter import ss_states

__all__ = []

STRUCTURES = ("per_input", "shared")


def per_input_spec(poles_per_input, n_repeat: int = 1) -> dict:
    return {"kind": "per_input", "poles": [np.tile(np.asarray(p, complex), n_repeat) for p in poles_per_input]}


def input_normal(A, B, *, tol: float = 1e-10):
    """``(T^-1 A T, T^-1 B)`` with ``T T^T = P`` the controllability Gramian (``A P A^T - P + B B^T = 0``): the
    input-normal (orthonormal-basis) form of a stable pair; uncontrollable directions (Gramian eigenvalues below
    *tol* times the largest) are dropped."""
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    P = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    s, U = np.linalg.eigh(0.5 * (P + P.T))
    keep = s > tol * max(float(s.max()), 1e-300)
    T = U[:, keep] * np.sqrt(s[keep])
    Tinv = (U[:, keep] / np.sqrt(s[keep])).T
    return Tinv @ A @ T, Tinv @ B


def shared_spec(A, B) -> dict:
    Ab, Bb = input_normal(A, B)
    return {"kind": "shared", "A": Ab, "B": Bb}


def n_basis(spec, n_u: int) -> int:
    if spec["kind"] == "shared":
        return spec["A"].shape[0]
    return sum(len(p) for p in spec["poles"])


def input_columns(spec, n_u: int) -> list[slice]:
    """Per input: the basis columns its response depends on."""
    if spec["kind"] == "shared":
        n = spec["A"].shape[0]
        return [slice(0, n)] * n_u
    offs = np.cumsum([0] + [len(p) for p in spec["poles"]])
    return [slice(int(a), int(b)) for a, b in zip(offs[:-1], offs[1:])]


def spec_poles(spec, n_u: int) -> list[np.ndarray]:
    """Poles per input (one repetition for per-input specs is the caller's business)."""
    if spec["kind"] == "shared":
        p = np.linalg.eigvals(spec["A"]).astype(complex)
        return [p.copy() for _ in range(n_u)]
    return [np.asarray(p, complex) for p in spec["poles"]]


def slowest_rate(spec) -> float:
    p = np.concatenate(spec_poles(spec, 1)) if spec["kind"] == "shared" else np.concatenate(spec["poles"])
    if p.size == 0:
        return np.inf
    return float(np.min(-np.log(np.maximum(np.abs(p), 1e-300))))


# ---------------------------------------------------------------------------------------------- design matrices
def designs(prob: _Problem, spec) -> list:
    """Per output group: ``(output indices, design)`` with columns ``[basis | feedthrough | nuisance]`` on all
    rows (experiments stacked; no feedthrough columns for a group without direct terms,
    :meth:`~sysid.estimation._lsq._Problem.group_columns`)."""
    if spec["kind"] == "per_input":
        secs = [_sections(p) for p in spec["poles"]]
        base = _base_regressors(prob, secs)
        return [(idx, _design(prob, base, row, f)) for (idx, row), f in zip(prob.out_groups, prob.group_feed)]
    # shared states: one dead time per input, the same for every output
    row = prob.out_groups[0][1]
    blocks = []
    for u in prob.us:
        ud = np.column_stack([_shift(u[:, [j]], int(row[j]))[:, 0] for j in range(u.shape[1])])
        cols = [ss_states(spec["A"], spec["B"], ud)]
        if prob.feed:
            cols.append(ud)
        blocks.append(np.hstack(cols))
    Phi = np.vstack(blocks)
    if prob.nuisance.shape[1]:
        Phi = np.hstack([Phi, prob.nuisance])
    nb = n_basis(spec, prob.n_inputs)
    out = []
    for g, (idx, _) in enumerate(prob.out_groups):
        cols = prob.group_columns(g, nb)
        out.append((idx, Phi if len(cols) == Phi.shape[1] else Phi[:, cols]))
    return out


def impulses(spec, n_u: int, feed: bool, T: int) -> list[np.ndarray]:
    """Per input ``j``: impulse responses ``(T, n_basis + n_feed)`` of the model columns to a unit impulse on that
    input at ``t = 0`` (the lags the regularising prior sees; dead times not included)."""
    nb = n_basis(spec, n_u)
    p = nb + (n_u if feed else 0)
    imp = np.zeros(T)
    imp[0] = 1.0
    out = []
    cols = input_columns(spec, n_u)
    for j in range(n_u):
        F = np.zeros((T, p))
        if spec["kind"] == "per_input":
            F[:, cols[j]] = _channel_regressors(imp, _sections(spec["poles"][j]))
        else:
            F[:, :nb] = ss_states(spec["A"], spec["B"][:, [j]], imp[:, None])
        if feed:
            F[0, nb + j] = 1.0
        out.append(F)
    return out


def responses(spec, n_u: int, feed: bool, z: np.ndarray) -> list[np.ndarray]:
    """Per input ``j``: ``(n_omega, n_basis + n_feed)`` complex responses of the model columns at ``z``."""
    nb = n_basis(spec, n_u)
    p = nb + (n_u if feed else 0)
    cols = input_columns(spec, n_u)
    out = [np.zeros((len(z), p), complex) for _ in range(n_u)]
    if spec["kind"] == "per_input":
        for j in range(n_u):
            A, B, _, _ = _cascade_ss(_sections(spec["poles"][j]))
            out[j][:, cols[j]] = _resolvent(A, B, z)[:, :, 0]
    else:
        V = _resolvent(spec["A"], spec["B"], z)                 # (n_omega, n, n_u)
        for j in range(n_u):
            out[j][:, :nb] = V[:, :, j]
    if feed:
        for j in range(n_u):
            out[j][:, nb + j] = 1.0
    return out


def _resolvent(A, B, z):
    """``(zI - A)^-1 B`` at every ``z``: ``(n_omega, n, m)`` via the Schur form."""
    n = A.shape[0]
    T, Z = scipy.linalg.schur(np.asarray(A, complex), output="complex")
    Bt = Z.conj().T @ np.asarray(B, float)
    out = np.empty((len(z), n, Bt.shape[1]), complex)
    eye = np.eye(n)
    for k, zk in enumerate(z):
        out[k] = Z @ scipy.linalg.solve_triangular(zk * eye - T, Bt)
    return out


# ---------------------------------------------------------------------------------------------- state space
def model_ss(spec, theta, feed, delays, dt, inputs, outputs) -> control.StateSpace:
    """Discrete ``StateSpace`` of the estimated model: coefficients *theta* ``(n_y, n_basis)``, feedthrough *feed*
    ``(n_y, n_u)`` or ``None``, dead times *delays* ``(n_y, n_u)`` as shift registers in front of the inputs."""
    n_y, n_u = delays.shape
    reg_len = [int(delays[:, j].max()) for j in range(n_u)]
    reg_off = np.cumsum([0] + reg_len)
    n_reg = int(reg_off[-1])
    gens = _generators(spec, delays, inputs)
    n = n_reg + sum(g[2].shape[0] for g in gens)
    At, Bt = np.zeros((n, n)), np.zeros((n, n_u))
    Ct, Dt = np.zeros((n_y, n)), np.zeros((n_y, n_u))
    names = []
    for j in range(n_u):
        o = int(reg_off[j])
        if reg_len[j]:
            Bt[o, j] = 1.0
            for k in range(1, reg_len[j]):
                At[o + k, o + k - 1] = 1.0
        names += [f"{inputs[j]}_delay{k + 1}" for k in range(reg_len[j])]
    pos = n_reg
    for (js, d, A, B, rows, cols, labels) in gens:
        m = A.shape[0]
        At[pos:pos + m, pos:pos + m] = A
        for c, j in enumerate(js):
            dj = d if np.ndim(d) == 0 else d[c]
            if dj == 0:
                Bt[pos:pos + m, j] = B[:, c]
            else:
                At[pos:pos + m, reg_off[j] + dj - 1] += B[:, c]
        for i in rows:
            Ct[i, pos:pos + m] = theta[i, cols]
        names += labels
        pos += m
    if feed is not None:
        for i in range(n_y):
            for j in range(n_u):
                d = int(delays[i, j])
                if d == 0:
                    Dt[i, j] = feed[i, j]
                else:
                    Ct[i, reg_off[j] + d - 1] += feed[i, j]
    return control.ss(At, Bt, Ct, Dt, dt, inputs=list(inputs), outputs=list(outputs), states=names)


def _generators(spec, delays, inputs):
    """Basis generators of the model: ``(inputs, delay(s), A, B, output rows, coefficient columns, state names)``;
    per-input bases get one copy per distinct dead time of their input."""
    n_y, n_u = delays.shape
    if spec["kind"] == "shared":
        d_in = [int(v) for v in delays[0]]
        n = spec["A"].shape[0]
        return [(list(range(n_u)), d_in, spec["A"], spec["B"], list(range(n_y)), slice(0, n),
                 [f"x{k + 1}" for k in range(n)])]
    gens = []
    cols = input_columns(spec, n_u)
    for j in range(n_u):
        A, B, _, _ = _cascade_ss(_sections(spec["poles"][j]))
        for d in sorted(set(delays[:, j].tolist())):
            rows = [i for i in range(n_y) if delays[i, j] == d]
            gens.append(([j], int(d), A, B, rows, cols[j],
                         [f"{inputs[j]}_obf{k + 1}" + (f"_d{int(d)}" if d else "") for k in range(A.shape[0])]))
    return gens
