"""Subspace, ARX, regularised and shared-basis GOBF estimation: exact recovery, independent dense computations,
bad input."""
import warnings

import control
import numpy as np
import pytest
import scipy.linalg

import sysid
from sysid.estimation._regularise import TCPrior, regularised_fit, tc_gram
from sysid.estimation._ssfilter import ss_free, ss_simulate


def _rng(k):
    return np.random.default_rng([k, 1701])


def _mimo(n=4, n_y=2, n_u=2, seed=3):
    """A stable discrete plant with real and complex poles (fixed, not random draws of control.drss)."""
    A = scipy.linalg.block_diag([[0.9, 0.2], [-0.2, 0.9]], [[0.6]], [[0.3]])[:n, :n]
    r = _rng(seed)
    return control.ss(A, r.standard_normal((n, n_u)), r.standard_normal((n_y, n)), np.zeros((n_y, n_u)), 1.0)


def _data(G, N=800, noise=0.0, seed=1):
    r = _rng(seed)
    u = r.standard_normal((N, G.ninputs))
    y = sysid._lti.simulate(G, u)
    y = y + noise * y.std(axis=0) * r.standard_normal(y.shape)
    return sysid.IOData(y=y, u=u, dt=1.0)


def _rel(G1, G2, w=np.linspace(0.01, 3.0, 60)):
    H1, H2 = sysid._lti.freqresp(G1, w), sysid._lti.freqresp(G2, w)
    return float(np.sqrt(np.sum(np.abs(H1 - H2) ** 2) / np.sum(np.abs(H2) ** 2)))


# ---------------------------------------------------------------------------------------------- state sequences
def test_schur_state_sequences_match_the_plain_recursion():
    G = _mimo()
    A, B, C, D = (np.asarray(m) for m in (G.A, G.B, G.C, G.D))
    u = _rng(2).standard_normal((300, 2))
    x0 = _rng(3).standard_normal(4)
    x, Y = x0.copy(), []
    for t in range(300):
        Y.append(C @ x + D @ u[t])
        x = A @ x + B @ u[t]
    assert np.allclose(ss_simulate(A, B, C, D, u, x0), Y, atol=1e-11)
    O = ss_free(A, C, 50)
    assert np.allclose(O[7], C @ np.linalg.matrix_power(A, 7), atol=1e-13)
    # a Jordan block (repeated pole) needs no special care
    J = np.array([[0.95, 1.0], [0.0, 0.95]])
    uj = _rng(4).standard_normal((200, 1))
    x, Yj = np.zeros(2), []
    for t in range(200):
        Yj.append(x[0])
        x = J @ x + np.array([0.0, uj[t, 0]])
    assert np.allclose(ss_simulate(J, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], uj)[:, 0], Yj, atol=1e-10)


# ---------------------------------------------------------------------------------------------- subspace
@pytest.mark.parametrize("method", ["cva", "moesp", "n4sid"])
def test_subspace_recovers_a_noise_free_mimo_plant(method):
    G = _mimo()
    res = sysid.estimate_subspace(_data(G), 4, method=method)
    assert isinstance(res, sysid.SubspaceResult) and res.model.nstates == 4
    assert np.allclose(np.sort_complex(res.model.poles()), np.sort_complex(np.linalg.eigvals(G.A)), atol=1e-6)
    assert _rel(res.model, G) < 1e-6
    assert np.all(res.fit_percent > 99.99)
    # the singular values drop after the true order; the AIC order is the true one
    s = res.singular_values
    assert s[3] / s[4] > 1e4
    assert sysid.estimate_subspace(_data(G)).order == 4


def test_subspace_feedthrough_delays_multiple_experiments_and_noise():
    G = control.ss(_mimo().A, _mimo().B, _mimo().C, [[0.5, 0.0], [0.0, -0.3]], 1.0)
    d = _data(G, N=3000, noise=0.05)
    res = sysid.estimate_subspace(d, 4, feedthrough=True)
    assert np.allclose(res.model.D, G.D, atol=0.05) and _rel(res.model, G) < 0.05
    no_d = sysid.estimate_subspace(d, 4)
    assert np.all(no_d.model.D == 0) and _rel(no_d.model, G) > 0.1
    # two experiments and a dead time of 2 samples on input 2: a shift register in front of it
    G0 = _mimo()
    u = _rng(6).standard_normal((2000, 2))
    ud = u.copy()
    ud[2:, 1], ud[:2, 1] = u[:-2, 1], 0.0
    dd = sysid.IOData(y=sysid._lti.simulate(G0, ud), u=u, dt=1.0)
    res2 = sysid.estimate_subspace([dd[:1000], dd[1000:]], 4, delays=[0, 2])
    assert res2.model.nstates == 6 and res2.delays.tolist() == [[0, 2], [0, 2]]
    w = np.linspace(0.01, 3.0, 60)
    H = sysid._lti.freqresp(G0, w) * np.exp(-1j * np.outer(w, [0, 2]))[:, None, :]
    assert np.allclose(sysid._lti.freqresp(res2.model, w), H, atol=1e-5 * np.abs(H).max())


def test_every_estimate_converts_to_continuous_time():
    """to_continuous inverts the ZOH discretisation for every estimator's model (dead times omitted on request)."""
    Gc = control.ss(control.tf([0.002, 1e-5], [1, 0.03, 2e-4]))
    Gd = control.sample_system(Gc, 10.0)
    u = _rng(30).standard_normal((600, 1))
    ud = np.r_[np.zeros((2, 1)), u[:-2]]
    d = sysid.IOData(y=sysid._lti.simulate(Gd, ud), u=u, dt=10.0)
    w = np.logspace(-4, -1.5, 20)
    ref = sysid._lti.freqresp(Gc, w)
    for res in (sysid.estimate_subspace(d, 2, delays=2), sysid.estimate_obf(d, poles=np.linalg.eigvals(Gd.A),
                                                                            delays=2, regularization="none"),
                sysid.estimate_obf(d, structure="shared", basis=Gd, delays=2, regularization="none")):
        with pytest.raises(ValueError, match="dead times"):
            res.to_continuous()
        H = sysid._lti.freqresp(res.to_continuous(delays="omit"), w)
        assert np.max(np.abs(H - ref)) < 1e-8 * np.max(np.abs(ref))


def test_subspace_bad_input():
    d = _data(_mimo(), N=100)
    with pytest.raises(ValueError, match="method"):
        sysid.estimate_subspace(d, 2, method="ssest")
    with pytest.raises(sysid.DataError, match="samples"):
        sysid.estimate_subspace(d[:30], 2, horizon=10)
    with pytest.raises(ValueError, match="horizon"):
        sysid.estimate_subspace(d, 9, horizon=2)
    with pytest.raises(ValueError, match="one dead time per input"):
        sysid.estimate_subspace(d, 2, delays=[[1, 0], [0, 0]])
    const = sysid.IOData(y=d.y, u=np.c_[d.u[:, 0], np.ones(100)], dt=1.0)
    with pytest.raises(sysid.DataError, match="not excited"):
        sysid.estimate_subspace(const, 2)
    with pytest.raises(TypeError):
        sysid.estimate_subspace(d, 2, bogus=1)


# ---------------------------------------------------------------------------------------------- ARX
def test_arx_recovers_an_arx_plant_and_matches_dense_least_squares():
    # y(t) = 0.7 y(t-1) - 0.1 y(t-2) + 0.5 u(t-1) + 0.2 u(t-2): an ARX(2, 2) plant
    G = control.tf([0.5, 0.2], [1, -0.7, 0.1], 1.0)
    d = _data(control.ss(G), N=500)
    res = sysid.estimate_arx(d, 2, 2)
    assert np.allclose(res.params, [[0.7, -0.1, 0.5, 0.2]], atol=1e-10)
    assert _rel(res.model, control.ss(G)) < 1e-9
    assert sysid.estimate_arx(d).na >= 2
    with pytest.raises(ValueError, match="both"):
        sysid.estimate_arx(d, na=2)


# ---------------------------------------------------------------------------------------------- regularisation
def test_tc_gram_and_posterior_against_dense_formulas():
    r = _rng(8)
    F = r.standard_normal((60, 3))
    K = 0.9 ** np.maximum.outer(np.arange(60), np.arange(60))
    assert np.allclose(tc_gram(F, 0.9), F.T @ K @ F, rtol=1e-12)
    # posterior mean, covariance and effective parameters by dense N x N linear algebra at the chosen
    # hyperparameters; the marginal likelihood at the optimum is not beaten by nearby hyperparameters
    N, p = 150, 3
    Phi = r.standard_normal((N, p))
    y = Phi @ np.array([1.0, 0.5, -0.2]) + 0.3 * r.standard_normal(N)
    prior = TCPrior([F])
    post = regularised_fit(Phi, y, prior)
    h = post.hyper
    P = h["lambda"] * prior.gram(h["alpha"])
    S = Phi @ P @ Phi.T + h["sigma2"] * np.eye(N)
    theta = P @ Phi.T @ np.linalg.solve(S, y)
    cov = P - P @ Phi.T @ np.linalg.solve(S, Phi @ P)
    hat = Phi @ P @ Phi.T @ np.linalg.inv(S)
    assert np.allclose(post.theta, theta, rtol=1e-8)
    assert np.allclose(post.cov, cov, rtol=1e-6, atol=1e-12)
    assert post.dof == pytest.approx(np.trace(hat), rel=1e-8)

    def nll(lam, alpha, s2):
        Sm = Phi @ (lam * prior.gram(alpha)) @ Phi.T + s2 * np.eye(N)
        return np.linalg.slogdet(Sm)[1] + y @ np.linalg.solve(Sm, y)

    best = nll(h["lambda"], h["alpha"], h["sigma2"])
    for f in (0.7, 1.4):
        assert nll(h["lambda"] * f, h["alpha"], h["sigma2"]) >= best - 1e-6
        assert nll(h["lambda"], h["alpha"], h["sigma2"] * f) >= best - 1e-6


def test_regularised_gobf_is_close_to_least_squares_on_rich_data_and_shrinks_on_poor_data():
    G = control.ss(control.tf([0.3, 0.1], [1, -1.2, 0.45], 1.0))
    rich = _data(G, N=3000, noise=0.05)
    poles = [0.6 + 0.3j, 0.6 - 0.3j, 0.5, 0.2]
    reg = sysid.estimate_obf(rich, poles=poles)
    ls = sysid.estimate_obf(rich, poles=poles, regularization="none")
    assert reg.regularization == "tc" and ls.regularization == "none"
    assert np.allclose(reg.params, ls.params, atol=0.02)
    assert reg.dof[0] <= ls.dof[0] and reg.dof[0] > 2
    # 40 noisy samples, 8 coefficients: the prior shrinks the estimate and its variance
    poor = _data(G, N=40, noise=0.5, seed=5)
    many = [0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2]
    reg_p = sysid.estimate_obf(poor, poles=many)
    ls_p = sysid.estimate_obf(poor, poles=many, regularization="none")
    assert np.linalg.norm(reg_p.params) < np.linalg.norm(ls_p.params)
    assert np.trace(reg_p.cov_params[0]) < np.trace(ls_p.cov_params[0])
    assert reg_p.dof[0] < 8


# ---------------------------------------------------------------------------------------------- shared basis
def test_shared_basis_holds_a_state_space_plant_with_n_states():
    """A 2x2 plant with 4 shared states: 4 poles per input (8 states) or one shared basis of 4 states."""
    G = _mimo()
    d = _data(G, N=1500, noise=0.01)
    sh = sysid.estimate_obf(d, structure="shared", n_poles=4)
    assert sh.structure == "shared" and sh.n_states == 4 and sh.model.nstates == 4
    assert _rel(sh.model, G) < 0.01
    pi = sysid.estimate_obf(d, poles=np.linalg.eigvals(np.asarray(G.A)))
    assert pi.model.nstates == 8
    # the basis given explicitly (in any coordinates) is brought to input-normal form: orthonormal functions
    T = _rng(3).standard_normal((4, 4))
    fixed = sysid.estimate_obf(d, structure="shared", basis=(T @ G.A @ np.linalg.inv(T), T @ G.B))
    A, B = fixed._spec["A"], fixed._spec["B"]
    assert np.allclose(A @ A.T + B @ B.T, np.eye(4), atol=1e-10)
    assert _rel(fixed.model, G) < 0.01
    fr = fixed.frequency_response(np.linspace(0.05, 3.0, 40))
    assert np.mean(fr.contains(sysid._lti.freqresp(G, fr.omega))) > 0.8
    with pytest.raises(ValueError, match="basis"):
        sysid.estimate_obf(d, structure="shared", poles=[0.5])
    with pytest.raises(ValueError, match="stable"):
        sysid.estimate_obf(d, structure="shared", basis=(np.eye(4) * 1.1, G.B))


def test_feedthrough_in_gobf_with_delays():
    G = control.ss(control.tf([0.4, 0.2, 0.1], [1, -0.5, 0.0], 1.0))          # direct term 0.4
    d = _data(G, N=1000)
    res = sysid.estimate_obf(d, poles=[0.5, 0.0], feedthrough=True, regularization="none")
    assert res.feedthrough_params[0, 0] == pytest.approx(0.4, abs=1e-6)
    assert _rel(res.model, G) < 1e-6
    shifted = sysid.IOData(y=np.r_[np.zeros((2, 1)), d.y[:-2]], u=d.u, dt=1.0)   # two more samples of dead time
    res2 = sysid.estimate_obf(shifted, poles=[0.5, 0.0], feedthrough=True, delays=2, regularization="none")
    assert _rel(res2.model, control.ss(G) * control.tf([1], [1, 0, 0], 1.0)) < 1e-6


def test_collinear_inputs_warn_naming_them():
    r = _rng(11)
    u = r.standard_normal((600, 2))
    u[:, 1] = u[:, 0] + 1e-3 * r.standard_normal(600)
    d = sysid.IOData(y=u @ [[1.0], [0.5]], u=u, dt=1.0, inputs=["feed", "bypass"])
    with pytest.warns(sysid.IllConditionedWarning, match="'bypass', 'feed' are nearly collinear|'feed', 'bypass'"):
        sysid.estimate_obf(d, poles=[0.5])
    with pytest.warns(sysid.IllConditionedWarning, match="collinear"):
        sysid.estimate_subspace(d, 1)


def test_shared_basis_refinement_gradient_and_convergence():
    """The output-error refinement of a shared basis: its Jacobian against finite differences, and from a
    perturbed start it finds the plant's poles (2x3 plant, 4 shared states, 5 % noise)."""
    from sysid.estimation._lsq import _prepare
    from sysid.estimation._shared import _cost_and_jacobian, refine_shared, to_block_form

    r = _rng(21)
    A = scipy.linalg.block_diag([[0.9, 0.2], [-0.2, 0.9]], [[0.95]], [[0.8]])
    G = control.ss(A, r.standard_normal((4, 3)), r.standard_normal((2, 4)), 0, 1.0)
    d = _data(G, N=3000, noise=0.05, seed=22)
    prob, D, _ = _prepare([d], None, "none")
    w = 1.0 / d.y.std(axis=0)
    kinds, alpha, Bc = to_block_form(A + 0.02, np.asarray(G.B))
    c0, _, g = _cost_and_jacobian(prob, kinds, alpha, Bc, w, D[0], True)
    p0 = np.concatenate([alpha, Bc.ravel()])
    num = []
    for k in range(len(p0)):
        p = p0.copy()
        p[k] += 1e-6
        c1, _, _ = _cost_and_jacobian(prob, kinds, p[:len(alpha)], p[len(alpha):].reshape(Bc.shape), w, D[0], False)
        num.append((c1 - c0) / 1e-6)
    assert np.max(np.abs(np.array(num) - 2 * g)) < 1e-3 * np.max(np.abs(num))
    A2, B2, info = refine_shared(prob, A + 0.03 * r.standard_normal((4, 4)),
                                 np.asarray(G.B) + 0.1 * r.standard_normal((4, 3)), w)
    assert info["status"] == "converged" and info["cost"][-1] < 0.1 * info["cost"][0]
    assert np.allclose(np.sort_complex(info["poles"]), np.sort_complex(np.linalg.eigvals(A)), atol=2e-3)
    sel = sysid.select_order(d, orders=[3, 4, 5], structure="shared", refine=True, delays=None, feedthrough=False)
    t = sel.table
    assert bool(t["refined"].any()) and sel.best_order >= 4 and _rel(sel.model, G) < 0.01


# ---------------------------------------------------------------------------------------------- per-output feedthrough
def _feed_plant():
    """SIMO plant with a direct term on output ``a`` only; 800 samples, 5 % output noise."""
    G = control.ss([[0.9, 0.0], [0.0, 0.6]], [[1.0], [0.5]], [[1.0, 0.3], [0.2, 1.0]], [[0.7], [0.0]], 1.0)
    rng = np.random.default_rng(3)
    u = rng.standard_normal((800, 1))
    y = sysid._lti.simulate(G, u)
    y = y + 0.05 * y.std(axis=0) * rng.standard_normal(y.shape)
    return sysid.IOData(y=y, u=u, dt=1.0, outputs=["a", "b"])


def test_feedthrough_per_output_obf_rows_match_separate_fits():
    d = _feed_plant()
    r = sysid.estimate_obf(d, poles=[[0.9, 0.6]], feedthrough=["a"], regularization="none")
    r1 = sysid.estimate_obf(d, poles=[[0.9, 0.6]], feedthrough=True, regularization="none")
    r0 = sysid.estimate_obf(d, poles=[[0.9, 0.6]], feedthrough=False, regularization="none")
    # each output's least squares is its own: row a is the fit with D, row b the fit without
    np.testing.assert_allclose(r.params[0], r1.params[0], rtol=1e-10)
    np.testing.assert_allclose(r.feedthrough_params[0], r1.feedthrough_params[0], rtol=1e-10)
    np.testing.assert_allclose(r.params[1], r0.params[1], rtol=1e-10)
    np.testing.assert_allclose(r.cov_params[1][:2, :2], r0.cov_params[1], rtol=1e-10)
    assert r.feedthrough_params[1, 0] == 0.0 and np.all(r.cov_params[1][2] == 0.0)
    assert r.feedthrough_outputs.tolist() == [True, False]
    assert abs(r.feedthrough_params[0, 0] - 0.7) < 0.05
    assert "direct feedthrough on a" in r.summary()
    # the same given as one bool per output, and with the automatic poles
    rb = sysid.estimate_obf(d, poles=[[0.9, 0.6]], feedthrough=[True, False], regularization="none")
    np.testing.assert_allclose(rb.feedthrough_params, r.feedthrough_params)
    ra = sysid.estimate_obf(d, n_poles=2, feedthrough=["a"])
    assert ra.feedthrough_params[1, 0] == 0.0 and abs(ra.feedthrough_params[0, 0] - 0.7) < 0.05
    assert np.all(ra.fit_percent > 90)


def test_feedthrough_per_output_subspace_and_selection():
    d = _feed_plant()
    rs = sysid.estimate_subspace(d, 2, feedthrough=["a"])
    D = np.asarray(rs.model.D)
    assert D[1, 0] == 0.0 and abs(D[0, 0] - 0.7) < 0.05
    assert rs.feedthrough == ["a"] and "direct feedthrough on a" in rs.summary()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sysid.OrderWarning)
        sel = sysid.select_order(d, orders=range(1, 4), feedthrough=["a"])
    assert set(sel.table["feedthrough"]) == {("a",)}
    assert np.asarray(sel.model.D)[1, 0] == 0.0


@pytest.mark.parametrize("bad, match", [(["c"], "must name outputs among 'a', 'b'"),
                                        ([True], "one bool per output"), (3.0, "must be True, False")])
def test_feedthrough_per_output_bad(bad, match):
    d = _feed_plant()
    with pytest.raises((ValueError, TypeError), match=match):
        sysid.estimate_obf(d, n_poles=1, feedthrough=bad)
    with pytest.raises((ValueError, TypeError), match=match):
        sysid.estimate_subspace(d, 1, feedthrough=bad)
