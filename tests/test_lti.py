"""The LTI helpers: frequency responses, simulation, exact tf->ss, pickling of python-control models."""
import pickle

import control
import numpy as np
import scipy.signal

import sysid
from sysid._lti import as_statespace, freqresp, simulate


def test_freqresp_matches_direct_evaluation_of_eq19():
    G = sysid.paper.plant()
    w = np.logspace(-6, 0, 100)
    H = freqresp(G, w)
    s = 1j * w
    gain, zeros, dens = sysid.paper.EQ19[(0, 1)]
    direct = gain * np.prod([s - z for z in zeros], axis=0) / np.prod([np.polyval(f, s) for f in dens], axis=0)
    np.testing.assert_allclose(H[:, 0, 1], direct, rtol=1e-12)
    S = as_statespace(G)
    assert S.nstates == 12 and list(S.output_labels) == ["x_MeAc", "x_H2O"]
    np.testing.assert_allclose(freqresp(S, w), H, rtol=1e-10)


def test_simulate_matches_scipy_dlsim():
    rng = np.random.default_rng(0)
    A = np.array([[0.9, 0.1], [0.0, 0.7]])
    B = np.array([[1.0, 0.0], [0.5, 1.0]])
    C = np.array([[1.0, -1.0]])
    D = np.array([[0.0, 0.2]])
    u = rng.standard_normal((50, 2))
    _, y_ref, _ = scipy.signal.dlsim((A, B, C, D, 1.0), u)
    y = simulate(control.ss(A, B, C, D, 1.0), u)
    np.testing.assert_allclose(y, y_ref, atol=1e-12)


def test_statespace_pickles_with_names():
    S = control.sample_system(as_statespace(sysid.paper.plant()), 60.0)
    back = pickle.loads(pickle.dumps(S))
    assert back.dt == 60.0 and list(back.input_labels) == ["reflux_ratio", "acetic_acid_feed"]
    np.testing.assert_array_equal(back.A, S.A)
