"""The symbolic model layer against independent derivations."""
from __future__ import annotations

import ctypes
import json
import shutil
import subprocess

import numpy as np
import pytest
import sympy as sp

from conftest import PAPER, POLAR, ROOT, run_cli, variant
from dptco_sym.expr import parse_expression
from dptco_sym.model import planar_arm, two_link

rng = np.random.default_rng(7)


def paper_printed_omega(q, qd, x, y):
    """The Omega printed in Section 6, typed from the paper."""
    c, s = np.cos(q[1]), np.sin(q[1])
    return np.array([
        [x[0], c * (2 * x[0] + x[1]) - s * (qd[1] * y[0] + qd[0] * y[1] + qd[1] * y[1]), x[1]],
        [0.0, c * x[0] + s * qd[0] * y[0], x[0] + x[1]],
    ])


def evaluate_json_regressor(doc, q, qd, x1, x2):
    table = {}
    for key, vals in (("coordinates", q), ("velocities", qd), ("x1", x1), ("x2", x2)):
        for name, val in zip(doc[key], vals):
            table[name] = val
    syms = {name: sp.Symbol(name) for name in table}
    out = np.array([[float(parse_expression(e, syms).subs({syms[k]: v for k, v in table.items()}))
                     for e in row] for row in doc["regressor"]])
    return out


def test_paper_regressor_json_matches_printed_omega():
    res = run_cli("regressor", PAPER, "--format", "json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["parameters"] == ["p1", "p2", "p3"] and doc["skew_symmetric"] is True
    for _ in range(25):
        q, qd, x, y = (rng.uniform(-3, 3, 2) for _ in range(4))
        np.testing.assert_allclose(evaluate_json_regressor(doc, q, qd, x, y),
                                   paper_printed_omega(q, qd, x, y), rtol=1e-13, atol=1e-13)


def test_two_link_christoffel_equals_printed_coriolis_and_properties():
    m = two_link()
    assert (m.christoffel_coriolis(m.M) - m.C).applyfunc(sp.simplify) == sp.zeros(2, 2)
    assert m.regressor_checks() == {"remainder_zero": True, "hessian_in_theta_zero": True,
                                    "zero_at_rest": True, "skew_symmetric": True}


def test_two_link_mass_bounds_match_notes():
    b = two_link().mass_bounds([(1.0, 2.0), (0.05, 0.2), (0.2, 0.5)])
    # closed form: eigenvalues of [[p1 + 2 p2, p3 + p2], [p3 + p2, p3]] at the extreme vertices
    def eig(p1, p2, p3):
        return np.linalg.eigvalsh(np.array([[p1 + 2 * p2, p3 + p2], [p3 + p2, p3]]))
    assert b.k_m_bar == pytest.approx(eig(2, 0.2, 0.5)[1], rel=1e-9)
    assert b.k_m_low == pytest.approx(eig(1, 0.2, 0.2)[0], rel=1e-9)
    assert round(b.k_m_bar, 4) == 2.6300 and round(b.k_m_low, 5) == 0.07889


def test_rho_is_a_true_sup_of_the_property_2_ratio():
    m = two_link()
    rho = m.rho_bound(samples=4000)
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


# ------------------------------------------------------------------ polar arm
def polar_M_C(q, qd, I, m):
    """Hand derivation: M = diag(I + m r^2, m); Christoffel C = [[m r rdot, m r thdot], [-m r thdot, 0]]."""
    r = q[1]
    M = np.array([[I + m * r**2, 0.0], [0.0, m]])
    C = np.array([[m * r * qd[1], m * r * qd[0]], [-m * r * qd[0], 0.0]])
    return M, C


def test_polar_arm_python_export_satisfies_property_2():
    res = run_cli("regressor", POLAR, "--format", "python")
    assert res.returncode == 0, res.stderr
    ns: dict = {}
    exec(compile(res.stdout, "polar_regressor.py", "exec"), ns)
    assert ns["PARAMETERS"] == ["I", "m"]
    for _ in range(25):
        q, qd, x1, x2 = (rng.uniform(-2, 2, 2) for _ in range(4))
        I, m = rng.uniform(0.1, 2.0, 2)
        M, C = polar_M_C(q, qd, I, m)
        np.testing.assert_allclose(ns["regressor"](q, qd, x1, x2) @ np.array([I, m]), M @ x1 + C @ x2,
                                   rtol=1e-12, atol=1e-12)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
def test_polar_arm_c_export_compiles_and_agrees(tmp_path):
    res = run_cli("regressor", POLAR, "--format", "c")
    assert res.returncode == 0, res.stderr
    src = tmp_path / "reg.c"
    src.write_text(res.stdout)
    lib = tmp_path / "libreg.so"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-O2", "-shared", "-fPIC", str(src), "-o", str(lib), "-lm"],
                   check=True)
    so = ctypes.CDLL(str(lib))
    dp = ctypes.POINTER(ctypes.c_double)
    so.dptco_regressor.argtypes = [dp] * 5
    for _ in range(25):
        q, qd, x1, x2 = (rng.uniform(-2, 2, 2) for _ in range(4))
        out = np.zeros(4)
        so.dptco_regressor(*(np.ascontiguousarray(a).ctypes.data_as(dp) for a in (q, qd, x1, x2, out)))
        I, m = rng.uniform(0.1, 2.0, 2)
        M, C = polar_M_C(q, qd, I, m)
        np.testing.assert_allclose(out.reshape(2, 2) @ np.array([I, m]), M @ x1 + C @ x2, rtol=1e-12, atol=1e-12)


def test_latex_and_casadi_exports():
    res = run_cli("regressor", PAPER, "--format", "latex")
    assert res.returncode == 0 and "\\Omega" in res.stdout and "\\begin{align}" in res.stdout
    f = two_link().export_casadi()
    assert f.name_in() == ["q", "qdot", "x1", "x2"] and f.name_out() == ["Omega"]
    q, qd, x, y = (rng.uniform(-2, 2, 2) for _ in range(4))
    np.testing.assert_allclose(np.array(f(q, qd, x, y)), paper_printed_omega(q, qd, x, y), atol=1e-14)


# ------------------------------------------------------------------ bad models
def _custom(doc, **model):
    doc["model"] = {"kind": "custom", "coordinates": ["th", "r"], "parameters": ["I", "m"],
                    "mass_matrix": [["I + m*r**2", "0"], ["0", "m"]],
                    "q_bounds": [[-3.14, 3.14], [0.2, 1.5]],
                    "theta": [0.3, 1.0], "theta_bounds": [[0.2, 0.4], [0.8, 1.2]]}
    doc["model"].update(model)
    doc["initial"]["theta_hat"] = [0.5, 0.5]


@pytest.mark.parametrize("edit, needle", [
    (dict(coriolis=[["0", "0"], ["0", "0"]]), "Property 1"),
    (dict(mass_matrix=[["I + m*r**2", "0", "0"], ["0", "m", "0"]]), "square"),
    (dict(mass_matrix=[["I + m*r**2", "m"], ["0", "m"]]), "symmetric"),
    (dict(mass_matrix=[["I + m*cosh(r)", "0"], ["0", "m"]]), "unknown function 'cosh'"),
    (dict(mass_matrix=[["__import__('os').system('touch MARKER')", "0"], ["0", "m"]]), "__import__"),
])
def test_bad_custom_models_exit_2_with_one_line(tmp_path, edit, needle):
    marker = tmp_path / "pwned"
    if "mass_matrix" in edit:
        edit = {"mass_matrix": [[e.replace("MARKER", str(marker)) for e in row] for row in edit["mass_matrix"]]}
    path = variant(tmp_path, lambda d: _custom(d, **edit), base=POLAR)
    res = run_cli("regressor", path, "--format", "json")
    assert res.returncode == 2
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert str(path) in lines[0] and "model" in lines[0] and needle in lines[0]
    assert not marker.exists()  # nothing was evaluated


# ------------------------------------------------------------------ planar arm
def newton_euler_planar(q, qd, qdd, mass, length, com, inertia):
    """Inverse dynamics of a planar revolute chain (no gravity) by Newton-Euler recursion."""
    n = len(q)
    phi = np.cumsum(q)
    w = np.cumsum(qd)
    a = np.cumsum(qdd)
    e = np.stack([np.cos(phi), np.sin(phi)], 1)
    ep = np.stack([-np.sin(phi), np.cos(phi)], 1)
    acc_o = np.zeros((n, 2))
    acc_c = np.zeros((n, 2))
    for i in range(n):
        acc_c[i] = acc_o[i] + com[i] * (a[i] * ep[i] - w[i] ** 2 * e[i])
        if i + 1 < n:
            acc_o[i + 1] = acc_o[i] + length[i] * (a[i] * ep[i] - w[i] ** 2 * e[i])
    cross = lambda u, v: u[0] * v[1] - u[1] * v[0]
    f_next, n_next = np.zeros(2), 0.0
    tau = np.zeros(n)
    for i in reversed(range(n)):
        f_i = mass[i] * acc_c[i] + f_next
        n_i = inertia[i] * a[i] + n_next + cross(com[i] * e[i], mass[i] * acc_c[i]) + cross(length[i] * e[i], f_next)
        tau[i] = n_i
        f_next, n_next = f_i, n_i
    return tau


def test_planar_three_link_regressor_matches_newton_euler():
    length = [0.9, 0.7, 0.4]
    model, deriv = planar_arm(length)
    assert model.p == 5 and deriv.base == ("J1R", "J2R", "J3R", "h2R", "h3R")
    mass, com, inertia = [2.0, 1.5, 0.7], [0.45, 0.3, 0.2], [0.12, 0.08, 0.02]
    theta = np.array(deriv.base_values(mass, com, inertia))
    f = model.casadi_functions()["Omega"]
    for _ in range(20):
        q, qd, qdd = (rng.uniform(-2, 2, 3) for _ in range(3))
        tau_regressor = np.array(f(q, qd, qdd, qd)) @ theta
        np.testing.assert_allclose(tau_regressor, newton_euler_planar(q, qd, qdd, mass, length, com, inertia),
                                   rtol=1e-10, atol=1e-10)


def test_planar_two_link_regrouping_is_the_paper_parameterisation():
    """For n = 2 the base parameters relate to the paper's p: p1 = J1R + J2R, p2 = l1 h2R, p3 = J2R."""
    model, deriv = planar_arm([1.0, 0.8])
    J1R, J2R, h2R = model.theta
    p = two_link()
    subs = {p.theta[0]: J1R + J2R, p.theta[1]: 1.0 * h2R, p.theta[2]: J2R}
    diff = (p.M.subs(subs).subs(dict(zip(p.q, model.q))) - model.M).applyfunc(sp.simplify)
    assert diff == sp.zeros(2, 2)


def test_derivation_script_runs():
    res = subprocess.run(["python", str(ROOT / "derivations" / "two_link.py")], capture_output=True, text=True,
                         cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "ALL CHECKS PASS" in res.stdout and "k_mbar = 2.6300" in res.stdout and "k_mlow = 0.07889" in res.stdout
