"""The one place where the toolbox talks to python-control's LTI objects.

The toolbox keeps time along rows, ``(n_samples, n_channels)``, like CSV files and pandas; python-control keeps
channels first.  The transposition happens here and nowhere else.
Frequency responses are returned as ``(n_omega, n_outputs, n_inputs)`` complex arrays.
"""
from __future__ import annotations

import copyreg
import re

import numpy as np
import control
import scipy.linalg
import scipy.signal

from ._util import check_finite_array

__all__ = ["freqresp", "simulate", "as_statespace", "is_discrete", "io_names", "system_name", "signal_name",
           "markov_parameters", "minimal_realization", "element", "advance", "leading_zero_samples"]

# suffixes python-control appends to the names of derived systems, and its generic names ("sys[12]")
_DERIVED_SUFFIX = re.compile(r"(\$(converted|sampled|copy|indexed|minreal|scaled|reduced))+$")
_GENERIC_NAME = re.compile(r"^sys\[\d+\]$")


def system_name(name) -> str | None:
    """A system name python-control accepts, from any text (e.g. a file name or a model file's free-text name).

    python-control reserves ``"."`` for the names of subsystems in interconnections and refuses it in a system
    name; it is replaced by ``"_"``.  Surrounding white space and the suffixes python-control appends to derived
    systems (``"$converted"``, ``"$sampled"``, ...) are dropped.  Returns None (python-control then picks its own
    generic name) for None, an empty name, or a generic name such as ``"sys[12]"``, which identifies nothing.
    """
    if name is None:
        return None
    text = _DERIVED_SUFFIX.sub("", str(name).strip()).strip()
    if not text or _GENERIC_NAME.match(text):
        return None
    return text.replace(".", "_")


def signal_name(name) -> str:
    """A signal (input or output) name python-control accepts: ``"."`` replaced by ``"_"`` (see
    :func:`system_name`)."""
    return str(name).replace(".", "_")


def _rebuild_statespace(A, B, C, D, dt, inputs, outputs, states, name):
    return control.ss(A, B, C, D, dt, inputs=inputs, outputs=outputs, states=states, name=name)


def _reduce_statespace(sys):
    return (_rebuild_statespace, (np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D),
                                  sys.dt, list(sys.input_labels), list(sys.output_labels), list(sys.state_labels),
                                  sys.name))


# python-control 0.10's StateSpace keeps a lambda and cannot be pickled; results and models must travel to Dask
# workers, so register a reducer that rebuilds the model from its matrices, dt and signal names.
copyreg.pickle(control.StateSpace, _reduce_statespace)


def is_discrete(sys) -> bool:
    """True for a sampled model (``dt > 0`` or ``dt is True``)."""
    dt = sys.dt
    return dt is not None and dt is not False and dt != 0


def pole_rates(model) -> np.ndarray:
    """The model's pole magnitudes as rates [rad/s], zero ones dropped: ``|p|`` for a continuous model,
    ``|log p| / dt`` for a sampled one (poles at ``z = 0``, e.g. dead-time samples, dropped)."""
    p = np.asarray(control.poles(model), dtype=complex)
    if is_discrete(model):
        dt = 1.0 if model.dt is True else float(model.dt)
        p = p[np.abs(p) > 1e-12]
        mag = np.abs(np.log(p)) / dt
    else:
        mag = np.abs(p)
    return mag[mag > 0]


def as_statespace(sys) -> control.StateSpace:
    """A ``StateSpace`` copy of *sys* keeping ``dt`` and signal names (MIMO tf->ss needs slycot)."""
    if isinstance(sys, control.StateSpace):
        return sys
    if isinstance(sys, control.TransferFunction):
        return _tf_to_block_ss(sys)
    raise TypeError(f"model must be a python-control StateSpace or TransferFunction, got {type(sys).__name__}")


def _siso_ss(num, den):
    """Controllable-form realisation of num/den in the frequency-scaled variable s/w0 (w0 = geometric mean of the
    pole magnitudes), mapped back: process-model coefficients span many decades and the plain companion form of
    them loses digits."""
    num = np.trim_zeros(np.atleast_1d(np.asarray(num, float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(den, float)), "f")
    if num.size == 0:
        num = np.zeros(1)
    if len(num) > len(den):
        raise ValueError("as_statespace: improper transfer function element (numerator degree above denominator)")
    n = len(den) - 1
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[num[-1] / den[0]]])
    roots = np.roots(den)
    mags = np.abs(roots[roots != 0])
    w0 = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    k = np.arange(n, -1, -1)
    den_s = den * w0 ** k
    num_full = np.concatenate([np.zeros(len(den) - len(num)), num])
    num_s = np.trim_zeros(num_full * w0 ** k, "f")
    if num_s.size == 0:
        num_s = np.zeros(1)
    a, b, c, d = scipy.signal.tf2ss(num_s / den_s[0], den_s / den_s[0])
    return w0 * a, w0 * b, c, d


def _tf_to_block_ss(sys: "control.TransferFunction") -> "control.StateSpace":
    """Exact (not minimal) state space of a MIMO transfer function: one realisation per element, stacked.

    slycot's minimal MIMO conversion (``control.tf2ss``) drifts by ~1e-4 relative for 7th-order process elements;
    the block form keeps the response exact (the column plant's 2x2 eq. (19) gives 12 states, as the paper counts).
    """
    ny, nu = sys.noutputs, sys.ninputs
    blocks = []
    D = np.zeros((ny, nu))
    for i in range(ny):
        for j in range(nu):
            if not np.any(np.asarray(sys.num[i][j], dtype=float)):
                continue  # a zero element needs no states
            a, b, c, d = _siso_ss(sys.num[i][j], sys.den[i][j])
            D[i, j] = d[0, 0]
            if a.shape[0]:
                blocks.append((i, j, a, b, c))
    n = sum(blk[2].shape[0] for blk in blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, nu))
    C = np.zeros((ny, n))
    pos = 0
    for i, j, a, b, c in blocks:
        m = a.shape[0]
        A[pos:pos + m, pos:pos + m] = a
        B[pos:pos + m, j] = b[:, 0]
        C[i, pos:pos + m] = c[0]
        pos += m
    return control.ss(A, B, C, D, sys.dt, inputs=list(sys.input_labels), outputs=list(sys.output_labels),
                      name=sys.name)


def markov_parameters(sys, n_samples: int) -> np.ndarray:
    """Impulse-response samples ``h_0 = D``, ``h_k = C A^(k-1) B`` of a sampled model, shape
    ``(n_samples, n_outputs, n_inputs)``.

    Zeros that the structure of ``A, B, C`` implies (a shift register in front of the dynamics) come out as exact
    zeros: every product in them has a zero factor.
    """
    ss = as_statespace(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    n_samples = int(n_samples)
    out = np.zeros((max(n_samples, 0), C.shape[0], B.shape[1]))
    if n_samples <= 0:
        return out
    out[0] = D
    X = B
    for k in range(1, n_samples):
        out[k] = C @ X
        X = A @ X
    return out


def leading_zero_samples(sys, rtol: float = 1e-12) -> np.ndarray:
    """Number of leading impulse-response samples ``h_0, h_1, ...`` that are zero, per element of a sampled model
    (an ``(n_outputs, n_inputs)`` int array; 0 for an element that is identically zero).

    A sample counts as zero when ``|h_k| <= rtol * max_k |h_k|`` over the first ``2 n + 2`` samples (``n``
    states): the structural zeros of a shift register are exact, and a model of order ``n`` whose samples
    ``h_0 .. h_n`` are all zero is zero.
    """
    ss = as_statespace(sys)
    h = markov_parameters(ss, 2 * ss.nstates + 2)
    ref = np.max(np.abs(h), axis=0)
    nonzero = np.abs(h) > rtol * ref[None]
    first = np.argmax(nonzero, axis=0)
    return np.where(ref > 0, first, 0).astype(int)


def element(sys, i: int, j: int) -> control.StateSpace:
    """The SISO element ``(i, j)`` of *sys* as a ``StateSpace`` (same ``A``; not minimal)."""
    ss = as_statespace(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    return control.ss(A, B[:, [j]], C[[i]], D[[i]][:, [j]], ss.dt, inputs=[ss.input_labels[j]],
                      outputs=[ss.output_labels[i]])


def advance(sys, d: int) -> control.StateSpace:
    """``z^d G(z)`` for a sampled SISO model whose first *d* impulse-response samples are zero: the model without
    a dead time of *d* samples.

    With ``h_k = C A^(k-1) B``, the realisation ``(A, A^d B, C, C A^(d-1) B)`` has the samples ``h_(k+d)``.  The
    states that only carried the dead time (a shift register) become unreachable or unobservable; remove them
    with :func:`minimal_realization`.
    """
    ss = as_statespace(sys)
    d = int(d)
    if d < 0:
        raise ValueError(f"d must be >= 0 samples, got {d}")
    if d == 0:
        return ss
    A, B, C = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C))
    Bd = B
    for _ in range(d - 1):
        Bd = A @ Bd
    Dd = C @ Bd
    Bd = A @ Bd
    return control.ss(A, Bd, C, Dd, ss.dt, inputs=list(ss.input_labels), outputs=list(ss.output_labels))


def _reachable(A, B, C, tol):
    """Orthogonal staircase: ``(Q' A Q, Q' B, C Q)`` with ``Q`` an orthonormal basis of the reachable subspace.

    Each step adds the part of ``(A - s I) Q_new`` orthogonal to the basis (``s`` the mean eigenvalue; the shift
    does not change the subspace and keeps the digits of a slow sampled model with ``A`` close to ``I``) whose
    singular values exceed *tol* times ``||A - s I||`` (``||B||`` for the first step).
    """
    n = A.shape[0]
    nb = float(np.linalg.norm(B, 2)) if B.size else 0.0
    if n == 0 or nb == 0.0:
        return np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((C.shape[0], 0))
    shift = float(np.trace(A)) / n
    As = A - shift * np.eye(n)
    na = max(float(np.linalg.norm(As, 2)), np.finfo(float).tiny)
    Q = np.zeros((n, 0))
    V, thresh = B, tol * nb
    while Q.shape[1] < n:
        for _ in range(2):                      # re-orthogonalise once: classical Gram-Schmidt twice is enough
            V = V - Q @ (Q.T @ V)
        U, s, _ = np.linalg.svd(V, full_matrices=False)
        r = int(np.sum(s > thresh))
        if r == 0:
            break
        U = U[:, :r]
        Q = np.hstack([Q, U])
        V, thresh = As @ U, tol * na
    Q = Q[:, :n]
    return Q.T @ A @ Q, Q.T @ B, C @ Q


def minimal_realization(sys, tol: float = 1e-10) -> control.StateSpace:
    """A minimal realisation of *sys*: the unreachable, then the unobservable states removed (orthogonal
    staircase, Van Dooren 1981), keeping ``dt`` and the signal names.

    *tol* is relative (module of :func:`_reachable`): states are removed only when they are unreachable or
    unobservable to that precision, e.g. the shift-register states left by :func:`advance`, or exactly cancelling
    pole-zero pairs.
    """
    ss = as_statespace(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    A, B, C = _reachable(A, B, C, tol)
    At, Ct, Bt = _reachable(A.T, C.T, B.T, tol)
    return control.ss(At.T, Bt.T, Ct.T, D, ss.dt, inputs=list(ss.input_labels), outputs=list(ss.output_labels))


def io_names(sys) -> tuple[list[str], list[str]]:
    """(input names, output names) of *sys*."""
    return list(sys.input_labels), list(sys.output_labels)


def freqresp(sys, omega) -> np.ndarray:
    """Frequency response of *sys* at *omega* [rad/s], shape ``(n_omega, n_outputs, n_inputs)``.

    Continuous models are evaluated at ``s = j omega``, sampled ones at ``z = exp(j omega dt)``.  State-space models
    are evaluated by a Hessenberg-free dense solve per frequency (fine for the orders used here).
    """
    omega = check_finite_array("omega", omega, ndim=1)
    if is_discrete(sys):
        dt = 1.0 if sys.dt is True else float(sys.dt)
        x = np.exp(1j * omega * dt)
    else:
        x = 1j * omega
    if isinstance(sys, control.StateSpace):
        A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
        n = A.shape[0]
        out = np.empty((len(omega), C.shape[0], B.shape[1]), dtype=complex)
        if n == 0:
            out[:] = D
            return out
        # complex Schur form A = Z T Z^H (robust for defective A, unlike an eigendecomposition); the solves are
        # batched over chunks of frequencies: one tiny LAPACK call per frequency dominates on a loaded machine
        T, Z = scipy.linalg.schur(A, output="complex")
        Bt = Z.conj().T @ B
        Ct = C @ Z
        eye = np.eye(n)
        chunk = max(1, min(256, 2_000_000 // (n * n + 1)))
        for a in range(0, len(x), chunk):
            xk = x[a:a + chunk]
            M = xk[:, None, None] * eye[None] - T[None]
            X = np.linalg.solve(M, np.broadcast_to(Bt, (xk.size,) + Bt.shape))
            out[a:a + chunk] = Ct[None] @ X + D[None]
        return out
    if isinstance(sys, control.TransferFunction):
        ny, nu = sys.noutputs, sys.ninputs
        out = np.empty((len(omega), ny, nu), dtype=complex)
        for i in range(ny):
            for j in range(nu):
                out[:, i, j] = np.polyval(sys.num[i][j], x) / np.polyval(sys.den[i][j], x)
        return out
    if isinstance(sys, control.FrequencyResponseData):
        return np.moveaxis(np.asarray(sys(x if is_discrete(sys) else 1j * omega, squeeze=False)), -1, 0)
    raise TypeError(f"model must be a python-control LTI object, got {type(sys).__name__}")


def simulate(sys, u, x0=None) -> np.ndarray:
    """Simulate a *sampled* model with input ``u`` of shape (n_samples, n_inputs); returns (n_samples, n_outputs).

    Zero initial state unless *x0* is given.  The caller's *u* is not modified.
    """
    if not is_discrete(sys):
        raise ValueError("simulate needs a sampled model (dt > 0); discretise a continuous model first "
                         "(control.sample_system)")
    ss = as_statespace(sys)
    u = check_finite_array("u", u)
    if u.ndim == 1:
        u = u[:, None]
    if u.shape[1] != ss.ninputs:
        raise ValueError(f"u must have {ss.ninputs} columns (model inputs), got {u.shape[1]}")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    n = A.shape[0]
    if n == 0:
        return u @ D.T
    x = np.zeros(n) if x0 is None else check_finite_array("x0", x0, ndim=1)
    # state recursion in blocks: X = [x(0..N-1)], computed by scipy.signal.lfilter would be unstable for high
    # orders; a plain loop on precomputed B u keeps it exact.
    Bu = u @ B.T
    X = np.empty((u.shape[0], n))
    for k in range(u.shape[0]):
        X[k] = x
        x = A @ x + Bu[k]
    return X @ C.T + u @ D.T
