"""Issue 6, third figure: reducing the GOBF model identified from the peer-benchmark data.

The peer benchmark's recipe is re-created here: eq. (19) sampled with ZOH at 60 s, +-1 random
binary inputs held 5 samples, 10 % white output noise; relH2 over 50 log-spaced omega in [1e-4, 0.05] rad/s
against the true (sampled) plant.  The reduced continuous model is compared like for like: sampled with ZOH at the
same 60 s.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import control

import sysid
from sysid import paper
from sysid._lti import freqresp, simulate

DT = 60.0
W50 = np.logspace(-4, np.log10(0.05), 50)


def zoh_elements(model_factors):
    """Block state space of the ZOH samples of SISO elements {(i, j): (zeros, poles, gain)}."""
    As, Bs, Cs = [], [], []
    for (i, j), (z, p, k) in model_factors.items():
        A, B, C, D = scipy.signal.zpk2ss(z, p, k)
        Ad, Bd, Cd, _, _ = scipy.signal.cont2discrete((A, B, C, D), DT, method="zoh")
        Bf = np.zeros((Ad.shape[0], 2))
        Bf[:, j] = Bd[:, 0]
        Cf = np.zeros((2, Ad.shape[0]))
        Cf[i] = Cd[0]
        As.append(Ad), Bs.append(Bf), Cs.append(Cf)
    return control.ss(scipy.linalg.block_diag(*As), np.vstack(Bs), np.hstack(Cs), np.zeros((2, 2)), DT)


def rel_h2(G, G0):
    return float(np.sqrt(np.sum(np.abs(G - G0) ** 2) / np.sum(np.abs(G0) ** 2)))


@pytest.mark.slow
def test_reduced_gobf_model_keeps_relh2_within_1p2_of_the_high_order_model():
    true_d = zoh_elements({ij: (np.asarray(z, float), np.concatenate([np.roots(f) for f in facs]), k)
                           for ij, (k, z, facs) in paper.EQ19.items()})
    rng = np.random.default_rng(20261212)
    n = 2000
    u = np.repeat(rng.choice([-1.0, 1.0], size=(n // 5, 2)), 5, axis=0)
    y0 = simulate(true_d, u)
    y = y0 + rng.standard_normal(y0.shape) * (0.10 * y0.std(axis=0))
    data = sysid.IOData(y=y, u=u, dt=DT, inputs=["u1", "u2"], outputs=["y1", "y2"])
    high = sysid.estimate_obf(data).model
    G0 = freqresp(true_d, W50)
    rel_high = rel_h2(freqresp(high, W50), G0)

    red = sysid.reduce_model(high, 3, weight="paper")       # weight GW, exact ZOH inverse of the GOBF model
    assert red.d2c == "zoh" and np.all(red.orders == 3)
    red_d = zoh_elements({ij: (np.asarray(z, complex), np.concatenate([np.roots(f) for f in facs]), g)
                          for ij, (g, z, facs) in red.factors.items()})
    rel_red = rel_h2(freqresp(red_d, W50), G0)
    assert rel_high < 0.03                                  # the GOBF estimate itself is sound
    assert rel_red <= 1.2 * rel_high, (rel_red, rel_high)
