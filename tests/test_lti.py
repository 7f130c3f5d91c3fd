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


def test_system_names_are_made_valid_for_python_control():
    from sysid._lti import signal_name, system_name

    assert system_name("reduced (eq. 19 form), physical units") == "reduced (eq_ 19 form), physical units"
    assert system_name("model.json") == "model_json"
    for generic in (None, "", "  ", "sys[12]", "sys[3]$converted", "sys[7]$sampled"):
        assert system_name(generic) is None
    assert system_name("plant$converted") == "plant"
    assert signal_name("co2.ppm") == "co2_ppm"
    control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], name=system_name("a.b.c"))   # accepted


def test_dead_time_is_separated_exactly_and_the_register_removed():
    """A 2-state element behind a 4-sample shift register: 4 + 1 leading zero samples (the hold adds one), and
    advancing by 4 gives the 2-state element back (same impulse response), without the register states."""
    from sysid._lti import advance, leading_zero_samples, markov_parameters, minimal_realization

    G = control.ss(np.array([[0.9, 0.2], [0.0, 0.6]]), [[0.0], [1.0]], [[1.0, 0.5]], [[0.0]], 2.0)
    Gd = sysid.add_io_delay(G, 4)
    assert Gd.nstates == 6
    assert leading_zero_samples(Gd).tolist() == [[5]]
    _, h_ref = scipy.signal.dimpulse((np.asarray(G.A), np.asarray(G.B), np.asarray(G.C), np.asarray(G.D), 2.0),
                                     n=30)
    np.testing.assert_allclose(markov_parameters(Gd, 34)[4:, 0, 0], h_ref[0][:, 0], atol=1e-14)
    E = minimal_realization(advance(Gd, 4))
    assert E.nstates == 2 and E.dt == 2.0
    np.testing.assert_allclose(markov_parameters(E, 30)[:, 0, 0], h_ref[0][:, 0], atol=1e-14)


def test_minimal_realization_keeps_near_cancellations_and_drops_exact_ones():
    from sysid._lti import minimal_realization

    near = control.tf(np.polymul([1, 2], [1, 0.02 * (1 + 1e-6)]), np.polymul([1, 3, 2.5], [1, 0.02]))
    exact = control.tf(np.polymul([1, 2], [1, 0.02]), np.polymul([1, 3, 2.5], [1, 0.02]))
    assert minimal_realization(near).nstates == 3
    m = minimal_realization(exact)
    assert m.nstates == 2
    w = np.logspace(-3, 2, 30)
    np.testing.assert_allclose(freqresp(m, w), freqresp(exact, w), rtol=1e-10)
