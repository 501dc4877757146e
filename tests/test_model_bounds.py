"""Property 3 (k_mlow, k_mbar) and Property 2 (rho) bounds against closed forms."""
from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from dptco_sym.model import two_link
from dptco_sym.model_bounds import mass_bounds, rho_bound

rng = np.random.default_rng(7)


def test_two_link_mass_bounds_match_notes():
    b = mass_bounds(two_link(), [(1.0, 2.0), (0.05, 0.2), (0.2, 0.5)])
    # closed form: eigenvalues of [[p1 + 2 p2, p3 + p2], [p3 + p2, p3]] at the extreme vertices
    def eig(p1, p2, p3):
        return np.linalg.eigvalsh(np.array([[p1 + 2 * p2, p3 + p2], [p3 + p2, p3]]))
    assert b.k_m_bar == pytest.approx(eig(2, 0.2, 0.5)[1], rel=1e-9)
    assert b.k_m_low == pytest.approx(eig(1, 0.2, 0.2)[0], rel=1e-9)
    assert round(b.k_m_bar, 4) == 2.6300 and round(b.k_m_low, 5) == 0.07889


def test_rho_is_a_true_sup_of_the_property_2_ratio():
    m = two_link()
    rho = rho_bound(m, samples=4000)
    f = sp.lambdify([m.q, m.qdot, m.x1, m.x2], m.Omega, "numpy")
    worst = 0.0
    for _ in range(5000):  # no sampled ratio exceeds rho
        q = rng.uniform(-np.pi, np.pi, 2)
        w = rng.normal(size=6) * 10 ** rng.uniform(-3, 3)
        val = np.linalg.norm(np.asarray(f(q, w[:2], w[2:4], w[4:]), dtype=float), 2)
        nw = np.linalg.norm(w)
        worst = max(worst, val / (nw + nw**2))
    assert worst <= rho.rho * (1 + 1e-9)
    # independent route for the degree-1 part: it is [x1, c(2 x1 + x2), x2; 0, c x1, x1 + x2] (x = x1,
    # c = cos q2); its sup over unit x and c in [-1, 1] on a dense deterministic grid.
    c = np.linspace(-1, 1, 1001)[:, None]
    phi = np.linspace(0, np.pi, 2001)[None, :]
    a, b = np.cos(phi), np.sin(phi)
    r1 = [a + 0 * c, c * (2 * a + b), b + 0 * c]
    r2 = [0 * c + 0 * a, c * a, a + b + 0 * c]
    g11 = sum(x * x for x in r1)
    g22 = sum(x * x for x in r2)
    g12 = sum(x * y for x, y in zip(r1, r2))
    smax = np.sqrt((g11 + g22) / 2 + np.sqrt(((g11 - g22) / 2) ** 2 + g12**2))
    assert rho.linear_part == pytest.approx(smax.max(), rel=1e-5)
    assert rho.quadratic_part < rho.linear_part == rho.rho
    assert rho.rho < 4.24  # tighter than the paper's printed constant
