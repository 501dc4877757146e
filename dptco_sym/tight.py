"""Tight certificate: the user's own graph, objective and gains checked by LMIs (docs/tight-certificate.md).

The paper bounds the constants of Lemma 3 (c_Delta, c_s, delta_bar and the Young weights of
eq:dot_W) by worst-case formulas valid for every graph and every gain. Here they are replaced
by matrix inequalities for the scenario at hand, composed by the small-gain theorem
(Theorem 1, eq:k and eq:O_s):

* U-layer (optimisation layer, eq:dot_U): ``U_P = e~_r' (P kron I_n) e~_r`` on the reachable
  set psi_1 = 0, ``dU_P/ds <= -alpha_1 U_P + kappa e~_s1' A_1 e~_s1`` at both vertices of
  g = mu_dot / mu^2 in [0, b~] (one LMI per vertex; g enters affinely).
* W-layer (tracking layer, eq:dot_W with the corrected W'):
  ``W_a = e~_s1' A_1 e~_s1 + a_2 (e~_s2' M(q) e~_s2 + ||theta~||^2 / 2)``,
  ``dW_a/ds <= -alpha_2 W_a + U_P + a_2 sigma_max / (2 eps_theta) ||theta||^2``; the
  variation of M(q) over the model box (Property 3) enters through an S-procedure.
* Small gain: ``l1 = kappa / alpha_2``, ``l2 = 1 / alpha_1``, ``l1 l2 = rho < 1``; the
  O-condition (eq:O_s) holds because alpha_1, alpha_2 > 0.

Everything is computed with ``n = 1`` blocks: for the quadratic objectives of the project
(Hessians h_i I_n) every matrix is ``X kron I_n``, and X <= 0 iff X kron I_n <= 0.

The checker (:func:`check_certificate`) rebuilds every matrix from the scenario and the stored
P and weights, and verifies each inequality by its own eigenvalues (NumPy, margin printed) and,
for small N, exactly in rational arithmetic (LDL' of the negated matrix with Fractions).
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, replace
from fractions import Fraction
from pathlib import Path

import numpy as np

from .errors import ComputationError, ScenarioError
from .system import Gains, NetworkedSystem

EPS = np.finfo(float).eps
EXACT_MAX_N = 26          #: exact rational re-check (fraction-free LDL') up to this many agents
ASSEMBLY_EXACT_MAX_N = 40  #: beyond EXACT_MAX_N: exact assembly, then float eigenvalues, up to this N
EPS_THETA = 0.5           #: Young weight of sigma theta~' theta (rate sigma (2 - eps_theta) on theta~)


# --------------------------------------------------------------- data
@dataclass(frozen=True)
class TightData:
    """Gain-independent data of the certificate (n = 1 blocks).

    ``k_m_rigorous`` says whether the Property 3 bounds are proved (then the verdict can be
    "certified") or obtained by a numeric search (then the verdict is at most "validated")."""

    N: int
    n: int
    L: np.ndarray          #: Laplacian (N, N)
    h: np.ndarray          #: Hessians h_i (grad f^i has Hessian h_i I_n)
    b_tilde: float
    k_m_low: np.ndarray
    k_m_bar: np.ndarray
    k_m_source: str
    k_m_rigorous: bool
    v0_sum_zero: bool      #: sum_i v^i(t0) = 0 (Proposition 1: the reachable set psi_1 = 0)

    @property
    def m0(self) -> np.ndarray:
        return (self.k_m_low + self.k_m_bar) / 2

    @property
    def r(self) -> np.ndarray:
        return (self.k_m_bar - self.k_m_low) / 2


def mass_bounds_source(system: NetworkedSystem) -> tuple[np.ndarray, np.ndarray, str, bool]:
    """Property 3 bounds used by the certificate, where they come from and whether they are proved.

    The proven enclosures of the model layer (interval arithmetic over the coordinates, exact at
    the parameter-box vertices) where every agent has a rigorous, positive one; otherwise the
    attained values of the bound search (sampled and refined coordinates: not a proof)."""
    from .constants import _proven_or_none

    bounds = system.mass_bounds()
    lo, hi = _proven_or_none(bounds, "k_m_low_proven"), _proven_or_none(bounds, "k_m_bar_proven")
    if lo is not None and hi is not None:
        return lo, hi, "model_bounds.mass_bounds, proven enclosure (interval arithmetic)", True
    return (np.asarray(system.k_m_low, float), np.asarray(system.k_m_bar, float),
            "model_bounds.mass_bounds (theta-box vertices exact, coordinates sampled and refined: not a proof)", False)


def tight_data(system: NetworkedSystem) -> TightData:
    """Collect the certificate's data; objectives whose Hessians are not h_i I_n are out of scope."""
    obj = system.objective
    Hs = obj.constant_hessians()
    if Hs is None:
        raise ScenarioError(system.scenario.path, "objective.kind",
                            "quadratic local objectives with Hessians h_i I_n (the tight certificate is proven for "
                            "quadratic costs only)", obj.kind)
    h = np.array([Hs[i][0, 0] for i in range(system.N)], float)
    for i in range(system.N):
        if not np.array_equal(Hs[i], h[i] * np.eye(system.n)):
            raise ScenarioError(system.scenario.path, "objective",
                                "quadratic local objectives with Hessians h_i I_n (the tight certificate's scope)",
                                f"agent {i} Hessian {Hs[i].tolist()}")
    lo, hi, src, rig = mass_bounds_source(system)
    v0 = np.asarray(system.scenario.initial.v, float).reshape(system.N, system.n)
    return TightData(system.N, system.n, np.asarray(system.graph.laplacian, float), h,
                     float(system.schedule.b_tilde), lo, hi, src, rig,
                     bool(np.all(v0.sum(axis=0) == 0)))


@dataclass(frozen=True)
class TightParams:
    """The certificate's free quantities: P (2N x 2N over [e~_varpi; e~_v], per coordinate), the
    W weights a_1 (per agent), a_2, the S-procedure multipliers tau, the rates alpha_1 (= c*_P),
    alpha_2 (= k~) and the small-gain product rho = l1 l2."""

    P: np.ndarray
    a1: np.ndarray
    a2: float
    tau: np.ndarray
    alpha1: float
    alpha2: float
    rho: float
    eps_theta: float = EPS_THETA

    @property
    def kappa(self) -> float:
        """c_Delta of the U-layer: dU_P/ds <= -alpha_1 U_P + kappa W (kappa = rho alpha_1 alpha_2)."""
        return self.rho * self.alpha1 * self.alpha2


# --------------------------------------------------------------- bases
def rational_basis(N: int) -> np.ndarray:
    """Basis of the reachable set {[e_varpi; e_v] : 1' e_v = 0} with entries 0, +-1 (columns
    e_k and e_{N+k} - e_{2N}); any basis gives the same definiteness (Sylvester)."""
    T = np.zeros((2 * N, 2 * N - 1), dtype=int)
    T[:N, :N] = np.eye(N, dtype=int)
    for k in range(N - 1):
        T[N + k, N + k] = 1
        T[2 * N - 1, N + k] = -1
    return T


def orthonormal_basis(N: int) -> np.ndarray:
    """Orthonormal basis of the same set (QR of the rational one)."""
    q, _ = np.linalg.qr(rational_basis(N).astype(float))
    return q


# --------------------------------------------------------------- matrices
def _mats(data: TightData, lib_exact: bool):
    """A0, B0, C0, Ds of the mapped optimisation layer on psi_1 = 0 (n = 1 blocks):
    de~_r/ds = (iota g I + c A0) e~_r + c B0 e~_s1 and D = c (C0 e~_r + Ds e~_s1)."""
    N = data.N
    if lib_exact:
        L = np.array([[Fraction(float(x)) for x in row] for row in data.L], dtype=object)
        H = np.diag([Fraction(float(x)) for x in data.h]).astype(object)
        H[H == 0] = Fraction(0)
        I = _eye(N, True)
        Z = _zeros(N, N, True)
    else:
        L, H, I, Z = data.L, np.diag(data.h), np.eye(N), np.zeros((N, N))
    LH = L + H
    A0 = np.block([[-LH, -I], [L, Z]])
    B0 = np.vstack([-LH, L])
    C0 = np.hstack([-LH, -I])
    return A0, B0, C0, -LH


def _eye(n, exact):
    if not exact:
        return np.eye(n)
    out = np.full((n, n), Fraction(0), dtype=object)
    for i in range(n):
        out[i, i] = Fraction(1)
    return out


def _zeros(a, b, exact):
    return np.full((a, b), Fraction(0), dtype=object) if exact else np.zeros((a, b))


def _diag(v, exact):
    if not exact:
        return np.diag(np.asarray(v, float))
    n = len(v)
    out = _zeros(n, n, True)
    for i in range(n):
        out[i, i] = v[i]
    return out


def _F(x, exact):
    return Fraction(float(x)) if exact else float(x)


def lmi_matrices(data: TightData, gains: Gains, prm: TightParams, exact: bool = False,
                 basis: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Every matrix inequality of the certificate as a symmetric matrix that must be negative
    definite: ``U_g0``, ``U_gb`` (eq:dot_U at g = 0 and g = b~), ``W`` (eq:dot_W'), and
    ``P_pos`` (-P restricted to psi_1 = 0). ``exact`` uses Fractions and the rational basis."""
    N = data.N
    A0, B0, C0, Ds = _mats(data, exact)
    if basis is None:
        basis = rational_basis(N) if exact else orthonormal_basis(N)
    T = basis.astype(object) if exact else basis
    if exact:
        T = np.vectorize(Fraction, otypes=[object])(T)
        P = np.vectorize(lambda x: Fraction(float(x)), otypes=[object])(prm.P)
    else:
        P = prm.P
    def F(x):
        return _F(x, exact)
    c, iota, bt = F(gains.c), F(gains.iota), F(data.b_tilde)
    a1 = [F(x) for x in prm.a1]
    a2 = F(prm.a2)
    tau = [F(x) for x in prm.tau]
    al1, al2, rho = F(prm.alpha1), F(prm.alpha2), F(prm.rho)
    kappa = rho * al1 * al2
    k1 = [F(x) for x in gains.k1]
    k2 = [F(x) for x in gains.k2]
    m0 = [F(lo) / 2 + F(hi) / 2 for lo, hi in zip(data.k_m_low, data.k_m_bar)]
    rr = [F(hi) / 2 - F(lo) / 2 for lo, hi in zip(data.k_m_low, data.k_m_bar)]
    A1 = _diag(a1, exact)
    I2N = _eye(2 * N, exact)
    out = {}
    for name, g in (("U_g0", F(0)), ("U_gb", bt)):
        Acl = iota * g * I2N + c * A0
        PA = P @ Acl
        tl = T.T @ (PA + PA.T + al1 * P) @ T
        tr = c * (T.T @ P @ B0)
        out[name] = np.block([[tl, tr], [tr.T, -kappa * A1]])
    # W-layer: z = (e1, e2, w, y), y the coordinates of e~_r in the basis T
    ny = T.shape[1]
    nz = 3 * N + ny
    def Z(a, b):
        return _zeros(a, b, exact)
    I = _eye(N, exact)
    E1 = np.hstack([I, Z(N, 2 * N + ny)])
    E2 = np.hstack([Z(N, N), I, Z(N, N + ny)])
    Wm = np.hstack([Z(N, 2 * N), I, Z(N, ny)])
    Y = np.hstack([Z(ny, 3 * N), _eye(ny, exact)])
    Dm = c * (Ds @ E1 + C0 @ T @ Y)                 # D = mu^iota varpi_dot / mu in the mu-clock
    K1, K2 = _diag(k1, exact), _diag(k2, exact)
    G = al2 * E2 - 2 * (K1 @ Dm)                     # per agent: alpha_2 e2 - 2 k1 D
    def sym(X):
        return (X + X.T) / 2
    Q = (E1.T @ _diag([2 * a1[i] * (iota * bt - k1[i]) for i in range(N)], exact) @ E1
         + 2 * sym(E1.T @ A1 @ E2)
         - 2 * sym(E1.T @ A1 @ Dm)
         - 2 * a2 * (E2.T @ K2 @ E2)
         + a2 * sym(E2.T @ _diag(m0, exact) @ G)
         + a2 * sym(E2.T @ Wm)
         + G.T @ _diag([tau[i] * rr[i] * rr[i] for i in range(N)], exact) @ G
         - Wm.T @ _diag(tau, exact) @ Wm
         + al2 * (E1.T @ A1 @ E1)
         - Y.T @ (T.T @ P @ T) @ Y)
    out["W"] = Q
    out["P_pos"] = -(T.T @ P @ T)
    assert Q.shape == (nz, nz)
    return out


# --------------------------------------------------------------- SDP
@dataclass(frozen=True)
class SdpResult:
    """One SDP solve: status, the optimal value and the certificate parameters (or None)."""

    status: str
    value: float | None
    params: TightParams | None
    k2: np.ndarray | None


def _solve_clarabel(prob) -> str | None:
    """Solve with Clarabel (warm-started from the previous solve of the same parametrised problem);
    on a solver error retry cold (a failed solve must not seed the next one), then with tighter
    and looser tolerances, and last with SCS. The solution is re-checked independently in any case,
    so the solver only proposes."""
    import warnings

    import cvxpy as cp

    msg = None
    tight_tol = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "tol_ktratio": 1e-8, "max_iter": 400}
    loose_tol = {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7, "max_iter": 500}
    attempts = [("CLARABEL", True, {}), ("CLARABEL", False, {}), ("CLARABEL", False, tight_tol),
                ("CLARABEL", False, loose_tol), ("CLARABEL", False, {"static_regularization_constant": 1e-7})]
    for solver, warm, opts in attempts:  # noqa: B007 - one solver today, named for the message
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=solver, warm_start=warm, **opts)
            return None
        except (cp.error.SolverError, ValueError, ArithmeticError) as exc:  # counts as infeasible here
            msg = f"solver error: {str(exc)[:80]}"
    return msg


def _reduced(data: TightData):
    Q = orthonormal_basis(data.N)
    A0, B0, C0, Ds = _mats(data, False)
    return Q, Q.T @ A0 @ Q, Q.T @ B0, C0 @ Q, Ds


class _RetryingSdp:
    """The common solve of the SDP forms: one retry with other numerics after a solver error."""

    def solve(self, c: float, iota: float, k1, alpha1: float, alpha2: float, rho: float,
              k2=None, a2: float = 1.0) -> SdpResult:
        """Solve at these parameters; after a solver error, once more with a_2 scaled by 0.7
        (the same problem up to the margin s, with different numerics)."""
        res = self._solve(c, iota, k1, alpha1, alpha2, rho, k2, a2)
        if res.params is None and res.status.startswith("solver error"):
            res = self._solve(c, iota, k1, alpha1, alpha2, rho, k2, 0.7 * a2)
        return res


class JointSdp(_RetryingSdp):
    """The joint LMI of both layers as one parametrised (DPP) cvxpy problem, compiled once per
    scenario: parameters (c, iota, k1, alpha_1, alpha_2, rho) and optionally k2; n = 1 blocks,
    reduced orthonormal coordinates of psi_1 = 0, normalisation a_2 = 1. With ``fixed_k2=False``
    it minimises max_i k2^i (k2 enters linearly); with ``fixed_k2=True`` it is a feasibility
    problem for given k2. Every LMI is imposed with margin ``s`` (matrix <= -s I)."""

    def __init__(self, data: TightData, fixed_k2: bool, s: float = 1e-6):
        import cvxpy as cp

        self.data, self.fixed_k2, self.s = data, fixed_k2, s
        # with k2 given the margin is a variable, maximised up to s (a robust interior point)
        sm = cp.Variable() if fixed_k2 else s
        self.sm = sm
        N = data.N
        Qb, Ar, Br, Cr, Ds = _reduced(data)
        self.Qb, self.Ar, self.Br, self.Cr, self.Ds = Qb, Ar, Br, Cr, Ds
        ny = Qb.shape[1]
        self.ny = ny
        nz = 3 * N + ny
        self.Pr = Pr = cp.Variable((ny, ny), symmetric=True)
        self.a1 = a1 = cp.Variable(N)
        self.tau = tau = cp.Variable(N)
        self.k2v = k2v = cp.Parameter(N) if fixed_k2 else cp.Variable(N)
        self.p_A = [cp.Parameter((ny, ny)) for _ in range(2)]     # iota g I + c Ar at both vertices
        self.p_cBr = cp.Parameter((ny, N))                       # c Br
        self.p_al1 = cp.Parameter(nonneg=True)
        self.p_al2 = cp.Parameter(nonneg=True)
        self.p_kappa = cp.Parameter(nonneg=True)
        self.p_e1coef = cp.Parameter(N)                          # 2 (iota b~ - k1_i) + alpha_2
        self.p_Dm = cp.Parameter((N, nz))                        # D as a row block over z
        self.p_const = cp.Parameter((nz, nz), symmetric=True)    # the terms without variables
        self.p_GG = [cp.Parameter((nz, nz), symmetric=True) for _ in range(N)]   # r_i^2 g_i g_i'
        cons = [a1 >= sm, tau >= 0, Pr >> sm * np.eye(ny)]
        for k in range(2):
            tl = Pr @ self.p_A[k] + self.p_A[k].T @ Pr + self.p_al1 * Pr
            tr = Pr @ self.p_cBr
            M = cp.bmat([[tl, tr], [tr.T, -self.p_kappa * cp.diag(a1)]])
            cons.append((M + M.T) / 2 << -sm * np.eye(ny + N))
        I, Z = np.eye(N), np.zeros
        E1 = np.hstack([I, Z((N, 2 * N + ny))])
        E2 = np.hstack([Z((N, N)), I, Z((N, N + ny))])
        Wm = np.hstack([Z((N, 2 * N)), I, Z((N, ny))])
        Y = np.hstack([Z((ny, 3 * N)), np.eye(ny)])
        self.E1, self.E2, self.Wm, self.Y = E1, E2, Wm, Y
        A1 = cp.diag(a1)
        e1a = E1.T @ A1
        terms = (E1.T @ cp.diag(cp.multiply(a1, self.p_e1coef)) @ E1
                 + e1a @ E2 + E2.T @ A1 @ E1
                 - (e1a @ self.p_Dm + (e1a @ self.p_Dm).T)
                 - 2 * (E2.T @ cp.diag(k2v) @ E2)
                 + self.p_const
                 - Wm.T @ cp.diag(tau) @ Wm
                 - Y.T @ Pr @ Y)
        for i in range(N):
            terms = terms + tau[i] * self.p_GG[i]
        cons.append((terms + terms.T) / 2 << -sm * np.eye(nz))
        if fixed_k2:
            cons.append(sm <= s)
            self.prob = cp.Problem(cp.Maximize(sm), cons)
        else:
            self.t = cp.Variable()
            cons.append(k2v <= self.t)
            self.prob = cp.Problem(cp.Minimize(self.t), cons)

    def _solve(self, c: float, iota: float, k1, alpha1: float, alpha2: float, rho: float,
              k2=None, a2: float = 1.0) -> SdpResult:
        d, N, ny = self.data, self.data.N, self.ny
        k1 = np.broadcast_to(np.asarray(k1, float), (N,)).copy()
        bt = d.b_tilde
        for k, g in enumerate((0.0, bt)):
            self.p_A[k].value = iota * g * np.eye(ny) + c * self.Ar
        self.p_cBr.value = c * self.Br
        self.p_al1.value, self.p_al2.value = alpha1, alpha2
        self.p_kappa.value = rho * alpha1 * alpha2
        self.p_e1coef.value = 2 * (iota * bt - k1) + alpha2
        Dm = c * (self.Ds @ self.E1 + self.Cr @ self.Y)
        self.p_Dm.value = Dm
        G = alpha2 * self.E2 - 2 * (np.diag(k1) @ Dm)
        m0 = d.m0
        cst = (self.E2.T @ np.diag(m0) @ G + G.T @ np.diag(m0) @ self.E2) / 2 \
            + (self.E2.T @ self.Wm + self.Wm.T @ self.E2) / 2
        self.p_const.value = a2 * (cst + cst.T) / 2
        for i in range(N):
            gi = G[i]
            self.p_GG[i].value = d.r[i] ** 2 * np.outer(gi, gi)
        if self.fixed_k2:
            self.k2v.value = a2 * np.broadcast_to(np.asarray(k2, float), (N,)).copy()
        err = _solve_clarabel(self.prob)
        if err is not None:
            return SdpResult(err, None, None, None)
        if self.prob.status not in ("optimal", "optimal_inaccurate") or self.Pr.value is None \
                or (self.fixed_k2 and not float(self.sm.value) > 0):
            return SdpResult(self.prob.status, None, None, None)
        u = np.zeros(2 * N)
        u[N:] = 1 / math.sqrt(N)
        Pr_v = (self.Pr.value + self.Pr.value.T) / 2
        P_full = self.Qb @ Pr_v @ self.Qb.T + float(np.trace(Pr_v)) / ny * np.outer(u, u)
        P_full = (P_full + P_full.T) / 2
        k2_out = np.asarray(self.k2v.value, float) / a2
        prm = TightParams(P_full, np.asarray(self.a1.value, float), a2,
                          np.maximum(np.asarray(self.tau.value, float), 0.0),
                          float(alpha1), float(alpha2), float(rho))
        val = float(self.prob.value) / a2 if not self.fixed_k2 else 0.0
        return SdpResult(self.prob.status, val, prm, k2_out)


def is_uniform(data: TightData) -> bool:
    """Identical agents (h, k_m): then every matrix is a polynomial in L and the LMIs split
    into one small block per Laplacian mode."""
    return bool(np.all(data.h == data.h[0]) and np.all(data.k_m_low == data.k_m_low[0])
                and np.all(data.k_m_bar == data.k_m_bar[0]))


class ModeSdp(_RetryingSdp):
    """The joint LMI for identical agents with uniform gains and weights, split by Laplacian
    modes (L = V diag(lambda) V'): mode k carries [xi_k; psi_k] (psi_1 = 0 dropped) and the
    mode-k parts of e~_s1, e~_s2 and w; with uniform a_1, tau the S-procedure term
    tau (r^2 ||G||^2 - ||w||^2) splits by modes as well. A solution of the mode blocks gives the
    full P = sum_k blocks (x) v_k v_k', which the checker verifies in agent coordinates.
    Same parameters and margin ``s`` as :class:`JointSdp`."""

    def __init__(self, data: TightData, fixed_k2: bool, s: float = 1e-6):
        import cvxpy as cp

        self.data, self.fixed_k2, self.s = data, fixed_k2, s
        # with k2 given the margin is a variable, maximised up to s (a robust interior point)
        sm = cp.Variable() if fixed_k2 else s
        self.sm = sm
        lam, V = np.linalg.eigh(data.L)
        lam[0] = 0.0
        self.lam, self.V = lam, V
        N = data.N
        self.Pk = [cp.Variable((1, 1) if k == 0 else (2, 2), symmetric=True) for k in range(N)]
        self.a1 = cp.Variable()
        self.tau = cp.Variable()
        self.k2v = cp.Parameter() if fixed_k2 else cp.Variable()
        self.p_A = [[cp.Parameter((1 if k == 0 else 2,) * 2) for _ in range(2)] for k in range(N)]
        self.p_cB = [cp.Parameter((1 if k == 0 else 2, 1)) for k in range(N)]
        self.p_al1 = cp.Parameter(nonneg=True)
        self.p_kappa = cp.Parameter(nonneg=True)
        self.p_e1coef = cp.Parameter()
        self.p_D = [cp.Parameter((1, 3 + (1 if k == 0 else 2))) for k in range(N)]
        self.p_const = [cp.Parameter((3 + (1 if k == 0 else 2),) * 2, symmetric=True) for k in range(N)]
        self.p_GG = [cp.Parameter((3 + (1 if k == 0 else 2),) * 2, symmetric=True) for k in range(N)]
        cons = [self.a1 >= sm, self.tau >= 0]
        for k in range(N):
            P = self.Pk[k]
            m = P.shape[0]
            cons.append(P >> sm * np.eye(m))
            for j in range(2):
                tl = P @ self.p_A[k][j] + self.p_A[k][j].T @ P + self.p_al1 * P
                tr = P @ self.p_cB[k]
                M = cp.bmat([[tl, tr], [tr.T, cp.reshape(-self.p_kappa * self.a1, (1, 1), order="C")]])
                cons.append((M + M.T) / 2 << -sm * np.eye(m + 1))
            nz = 3 + m
            e1 = np.eye(nz)[0:1]
            e2 = np.eye(nz)[1:2]
            wv = np.eye(nz)[2:3]
            Y = np.eye(nz)[3:]
            Dk = self.p_D[k]
            terms = (self.a1 * self.p_e1coef * (e1.T @ e1)
                     + self.a1 * (e1.T @ e2 + e2.T @ e1)
                     - self.a1 * (e1.T @ Dk + Dk.T @ e1)
                     - 2 * self.k2v * (e2.T @ e2)
                     + self.p_const[k]
                     - self.tau * (wv.T @ wv)
                     + self.tau * self.p_GG[k]
                     - Y.T @ P @ Y)
            cons.append((terms + terms.T) / 2 << -sm * np.eye(nz))
        if fixed_k2:
            cons.append(sm <= s)
            self.prob = cp.Problem(cp.Maximize(sm), cons)
        else:
            self.prob = cp.Problem(cp.Minimize(self.k2v), cons)

    def _solve(self, c: float, iota: float, k1, alpha1: float, alpha2: float, rho: float,
              k2=None, a2: float = 1.0) -> SdpResult:
        d, N = self.data, self.data.N
        k1 = float(np.max(k1))
        h, bt, m0, r = float(d.h[0]), d.b_tilde, float(d.m0[0]), float(d.r[0])
        for k in range(N):
            lam = self.lam[k]
            if k == 0:
                A, B, C = np.array([[-h]]), np.array([[-h]]), np.array([[-h]])
            else:
                A = np.array([[-(lam + h), -1.0], [lam, 0.0]])
                B = np.array([[-(lam + h)], [lam]])
                C = np.array([[-(lam + h), -1.0]])
            m = A.shape[0]
            for j, g in enumerate((0.0, bt)):
                self.p_A[k][j].value = iota * g * np.eye(m) + c * A
            self.p_cB[k].value = c * B
            nz = 3 + m
            e2 = np.eye(nz)[1:2]
            wv = np.eye(nz)[2:3]
            Dk = c * (-h - lam) * np.eye(nz)[0:1] + c * C @ np.eye(nz)[3:]
            self.p_D[k].value = Dk
            G = alpha2 * e2 - 2 * k1 * Dk
            cst = m0 * (e2.T @ G + G.T @ e2) / 2 + (e2.T @ wv + wv.T @ e2) / 2
            self.p_const[k].value = a2 * (cst + cst.T) / 2
            self.p_GG[k].value = r**2 * (G.T @ G)
        self.p_al1.value = alpha1
        self.p_kappa.value = rho * alpha1 * alpha2
        self.p_e1coef.value = 2 * (iota * bt - k1) + alpha2
        if self.fixed_k2:
            self.k2v.value = a2 * float(np.max(k2))
        err = _solve_clarabel(self.prob)
        if err is not None:
            return SdpResult(err, None, None, None)
        if self.prob.status not in ("optimal", "optimal_inaccurate") or self.a1.value is None \
                or (self.fixed_k2 and not float(self.sm.value) > 0):
            return SdpResult(self.prob.status, None, None, None)
        V = self.V
        p11 = np.array([self.Pk[k].value[0, 0] for k in range(N)])
        p12 = np.array([0.0] + [self.Pk[k].value[0, 1] for k in range(1, N)])
        p22 = np.array([p11[0]] + [self.Pk[k].value[1, 1] for k in range(1, N)])
        P_full = np.block([[V @ np.diag(p11) @ V.T, V @ np.diag(p12) @ V.T],
                           [V @ np.diag(p12) @ V.T, V @ np.diag(p22) @ V.T]])
        P_full = (P_full + P_full.T) / 2
        k2_out = np.full(N, float(self.k2v.value) / a2)
        prm = TightParams(P_full, np.full(N, float(self.a1.value)), a2,
                          np.full(N, max(float(self.tau.value), 0.0)), float(alpha1), float(alpha2), float(rho))
        return SdpResult(self.prob.status, float(self.k2v.value) / a2 if not self.fixed_k2 else 0.0, prm, k2_out)


def make_sdp(data: TightData, fixed_k2: bool, s: float = 1e-6):
    """ModeSdp for identical agents, JointSdp otherwise."""
    return ModeSdp(data, fixed_k2, s) if is_uniform(data) else JointSdp(data, fixed_k2, s)


# --------------------------------------------------------------- exact / float checks
def exact_negative_definite(M: np.ndarray) -> tuple[bool, int | None]:
    """-M positive definite, decided exactly. The rational entries are brought to integers by their
    common denominator, then fraction-free (Bareiss) elimination without pivoting gives the leading
    principal minors of -M as its pivots: all > 0 iff -M > 0 (Sylvester's criterion). Integers
    only, so there is no gcd per operation. Returns (holds, first failing pivot)."""
    from fractions import Fraction

    rows = [[-Fraction(x) for x in row] for row in M.tolist()]
    den = 1
    for row in rows:
        for x in row:
            den = math.lcm(den, x.denominator)
    A = [[x.numerator * (den // x.denominator) for x in row] for row in rows]
    n = len(A)
    prev = 1
    for k in range(n):
        piv = A[k][k]
        if piv <= 0:
            return False, k
        rowk = A[k]
        for i in range(k + 1, n):
            rowi = A[i]
            aik = rowi[k]
            for j in range(k + 1, n):
                rowi[j] = (piv * rowi[j] - aik * rowk[j]) // prev   # exact: Bareiss
        prev = piv
    return True, None


def rounding_bound(M: np.ndarray) -> float:
    """A bound on the error of the computed largest eigenvalue of the float matrix M, assembly
    included: 64 n eps ||M||_F (backward stability of the symmetric eigensolver, |lambda^ -
    lambda| <= p(n) eps ||M||_2, with a generous p(n), plus a few roundings per entry)."""
    return 64.0 * M.shape[0] * EPS * float(np.linalg.norm(M))


def u_gain_min(data: TightData, gains: Gains, prm: TightParams) -> float:
    """For fixed P, a_1 and alpha_1 the smallest kappa with both U-layer LMIs (a generalised
    eigenvalue: the Schur complement c^2 A1^-1/2 Br' P (-S)^-1 P Br A1^-1/2, S = He(P A) + alpha_1 P < 0)."""
    N = data.N
    A0, B0, _, _ = _mats(data, False)
    T = orthonormal_basis(N)
    P = prm.P
    out = 0.0
    Ai = np.diag(1 / np.sqrt(prm.a1))
    for g in (0.0, data.b_tilde):
        Acl = gains.iota * g * np.eye(2 * N) + gains.c * A0
        S = T.T @ (P @ Acl + Acl.T @ P + prm.alpha1 * P) @ T
        S = (S + S.T) / 2
        if np.linalg.eigvalsh(S).max() >= 0:
            return math.inf
        Bt = gains.c * (T.T @ P @ B0) @ Ai
        X = Bt.T @ np.linalg.solve(-S, Bt)
        out = max(out, float(np.linalg.eigvalsh((X + X.T) / 2).max()))
    return out


def k2_bound(data: TightData, gains: Gains, prm: TightParams) -> float:
    """The smallest common k2 for which the W-layer LMI holds with the stored P and weights
    (bisection on the monotone largest eigenvalue; inf if none)."""
    def lmax(k):
        g = replace(gains, k2=np.full(data.N, k))
        return float(np.linalg.eigvalsh(lmi_matrices(data, g, prm)["W"]).max())
    hi = max(1.0, float(np.max(gains.k2)))
    while lmax(hi) >= 0:
        hi *= 2
        if hi > 1e30:
            return math.inf
    lo = 0.0
    for _ in range(80):
        mid = (lo + hi) / 2
        if lmax(mid) < 0:
            hi = mid
        else:
            lo = mid
    return hi


# --------------------------------------------------------------- certificate
INEQUALITY_DOC = {
    "U_g0": "eq:dot_U at g = mu_dot/mu^2 = 0: [[He(P(c A0)) + alpha_1 P, c P B0], [., -kappa A_1]] < 0 on psi_1 = 0",
    "U_gb": "eq:dot_U at g = b~: [[He(P(iota b~ I + c A0)) + alpha_1 P, c P B0], [., -kappa A_1]] < 0 on psi_1 = 0",
    "W": "eq:dot_W' (corrected W, free weights, S-procedure for M(q) in [k_mlow, k_mbar]): "
         "quadratic form in (e~_s1, e~_s2, w, e~_r) < 0",
    "P_pos": "U_P > 0 on psi_1 = 0 (sandwich bounds delta_low, delta_bar)",
}


def constants_of(data: TightData, gains: Gains, prm: TightParams) -> dict:
    """The PT-ISS constants of both layers and the small-gain quantities (eq:con1, eq:con2, eq:k)."""
    T = orthonormal_basis(data.N)
    ev = np.linalg.eigvalsh(T.T @ prm.P @ T)
    kappa = prm.kappa
    return {"c_star": prm.alpha1, "c_Delta": kappa, "c_s": 1.0, "k_tilde": prm.alpha2,
            "delta_low": float(ev[0]), "delta_bar": float(ev[-1]),
            "eps_low": float(min(prm.a1.min(), prm.a2 * data.k_m_low.min(), prm.a2 / 2)),
            "eps_bar": float(max(prm.a1.max(), prm.a2 * data.k_m_bar.max(), prm.a2 / 2)),
            "l1": kappa / prm.alpha2, "l2": 1.0 / prm.alpha1, "l1_l2": kappa / (prm.alpha1 * prm.alpha2),
            "rho": prm.rho, "eps_theta": prm.eps_theta,
            "sigma_theta_rate": float(np.min(gains.sigma) * (2 - prm.eps_theta)),
            "theta_gain": float(prm.a2 * np.max(gains.sigma) / (2 * prm.eps_theta))}


def scalar_inequalities(data: TightData, gains: Gains, prm: TightParams) -> list[dict]:
    """The scalar conditions: DC1, sigma >= b~ (lem:PT-Mapping, eq:dot_hat_theta^i), the theta~ rate, eq:k,
    eq:O_s, weights."""
    kappa = prm.kappa
    l12 = kappa / (prm.alpha1 * prm.alpha2) if prm.alpha1 > 0 and prm.alpha2 > 0 else math.inf
    rows = [
        ("DC1", "iota > 2", gains.iota - 2.0),
        ("sigma_ge_b_tilde", "min_i sigma^i >= b~ (lem:PT-Mapping, eq:dot_hat_theta^i)",
         float(np.min(gains.sigma)) - data.b_tilde),
        ("theta_rate", "min_i sigma^i (2 - eps_theta) >= alpha_2 (rate of the theta~ part of W')",
         float(np.min(gains.sigma)) * (2 - prm.eps_theta) - prm.alpha2),
        ("eq_k", "l1 l2 = kappa / (alpha_1 alpha_2) < 1 (small gain)", 1.0 - l12),
        ("eq_O_s", "min(alpha_1, alpha_2) > 0 (O-condition: sup 2 s / min(alpha_1 s, alpha_2 s) finite)",
         min(prm.alpha1, prm.alpha2)),
        ("weights", "a_1 > 0, a_2 > 0, 0 < eps_theta < 2",
         min(float(prm.a1.min()), prm.a2, prm.eps_theta, 2 - prm.eps_theta)),
        ("tau_nonneg", "tau >= 0 (S-procedure multipliers)", float(prm.tau.min())),
        ("k_m_low_pos", "k_mlow > 0 (Property 3; W' is positive definite)", float(data.k_m_low.min())),
    ]
    out = []
    for name, rule, margin in rows:
        strict = name not in ("sigma_ge_b_tilde", "theta_rate", "tau_nonneg")
        ok = margin > 0 if strict else margin >= 0
        out.append({"name": name, "rule": rule, "value": float(margin), "margin": float(margin), "holds": bool(ok)})
    return out


def _scaled_lambda_max(M: np.ndarray) -> tuple[float, float]:
    """Largest eigenvalue of the Jacobi-scaled D M D, D = diag(|M_ii|^-1/2), and its rounding bound.
    The congruence keeps the inertia and puts the margin on a scale of one (a negative definite M
    has a negative diagonal)."""
    dg = np.abs(np.diag(M))
    D = 1 / np.sqrt(np.where(dg > 0, dg, 1.0))
    Ms = M * D[:, None] * D[None, :]
    return float(np.linalg.eigvalsh(Ms).max()), rounding_bound(Ms)


def matrix_inequalities(data: TightData, gains: Gains, prm: TightParams, exact: bool | None = None,
                        with_matrix: bool = False) -> list[dict]:
    """Each LMI: its largest eigenvalue (NumPy, orthonormal basis), margin = -lambda_max, the
    rounding bound, and, for N <= EXACT_MAX_N, the exact rational decision. ``exact``: None chooses by
    N, True forces the exact decision, False is a float screen (no exact work at all)."""
    mats = lmi_matrices(data, gains, prm)
    auto = exact is None
    if auto:
        exact = data.N <= EXACT_MAX_N
    ex = lmi_matrices(data, gains, prm, exact=True) if exact else None
    asm = lmi_matrices(data, gains, prm, exact=True) if (auto and not exact and data.N <= ASSEMBLY_EXACT_MAX_N) \
        else None
    out = []
    for name, M in mats.items():
        M = (M + M.T) / 2
        lam, bound = _scaled_lambda_max(M)
        d = {"name": name, "rule": INEQUALITY_DOC[name], "dim": int(M.shape[0]), "lambda_max": lam,
             "lambda_max_unscaled": float(np.linalg.eigvalsh(M).max()),
             "margin": -lam, "rounding_bound": bound, "float_holds": bool(-lam > bound)}
        if ex is not None:
            ok, k = exact_negative_definite(ex[name])
            d["exact_holds"] = ok
            if not ok:
                d["exact_failing_pivot"] = k
            d["holds"] = bool(ok)
            d["rigorous"] = True
            d["checked_by"] = "exact rational LDL' + NumPy eigenvalues"
        elif asm is not None:
            # entries assembled exactly, rounded once: the float matrix is within eps/2 per entry
            # of the exact one; 64 n eps ||.||_F bounds the rounding of a backward-stable symmetric
            # eigensolver in practice, but LAPACK proves no such constant: validated, not certified
            Mx = np.array(asm[name].tolist(), dtype=float)
            lx, bx = _scaled_lambda_max((Mx + Mx.T) / 2)
            d.update({"exact_assembly_margin": -lx, "exact_assembly_rounding_bound": bx})
            d["holds"] = bool(-lx > bx)
            d["rigorous"] = False
            d["checked_by"] = ("exact assembly (rational basis), NumPy eigenvalues, margin > rounding bound "
                               "(validated: the eigensolver's error constant is not proven)")
        else:
            d["holds"] = bool(-lam > bound)
            d["rigorous"] = False
            d["checked_by"] = "NumPy eigenvalues of the float assembly, margin > rounding bound (validated)"
        if with_matrix:
            d["matrix"] = M.tolist()
        out.append(d)
    return out


@dataclass(frozen=True)
class TightCertificate:
    """A checked tight certificate: gains, parameters, constants and every inequality."""

    scenario: str
    gains: Gains
    params: TightParams
    constants: dict
    inequalities: list
    k_m: dict
    verdict: str                    #: "certified (tight)", "validated (tight)" or "fails"
    notes: tuple = ()

    @property
    def holds(self) -> bool:
        return all(d["holds"] for d in self.inequalities)

    def to_dict(self, with_matrices: bool = True) -> dict:
        g, p = self.gains, self.params
        ineq = self.inequalities if with_matrices else [{k: v for k, v in d.items() if k != "matrix"}
                                                         for d in self.inequalities]
        return {"kind": "tight", "scenario": self.scenario, "verdict": self.verdict,
                "gains": {"c": g.c, "iota": g.iota, "k1": g.k1.tolist(), "k2": g.k2.tolist(),
                          "sigma": g.sigma.tolist()},
                "P": p.P.tolist(),
                "P_layout": "per coordinate block over [e~_varpi; e~_v] (2N x 2N); U_P = e~_r' (P kron I_n) e~_r, "
                            "agent-major coordinates as in the scaled state",
                "weights": {"a1": p.a1.tolist(), "a2": p.a2, "tau": p.tau.tolist(), "eps_theta": p.eps_theta},
                "rates": {"alpha1": p.alpha1, "alpha2": p.alpha2, "rho": p.rho},
                "constants": self.constants, "k_m": self.k_m, "inequalities": ineq, "notes": list(self.notes)}


def evaluate(system: NetworkedSystem, gains: Gains, prm: TightParams, data: TightData | None = None,
             with_matrix: bool = False, exact: bool | None = None) -> TightCertificate:
    """Check a parameter set for gains: every matrix and scalar inequality, the constants and the verdict.
    ``exact=False`` screens with float eigenvalues only (never a certified verdict)."""
    data = data or tight_data(system)
    ineq = (matrix_inequalities(data, gains, prm, exact=exact, with_matrix=with_matrix)
            + scalar_inequalities(data, gains, prm))
    kb = k2_bound(data, gains, prm)
    ineq.append({"name": "k2_bound", "rule": "min_i k2^i >= smallest common k2 for which the W LMI holds "
                 "with these P and weights (reported; the W LMI is the inequality)",
                 "value": kb, "actual": float(np.min(gains.k2)), "margin": float(np.min(gains.k2)) - kb,
                 "holds": bool(np.min(gains.k2) >= kb)})
    notes = []
    if not data.v0_sum_zero:
        notes.append("sum_i v^i(t0) != 0: the reachable set psi_1 = 0 of Proposition 1 does not contain "
                     "the initial state, so the certificate does not cover this run")
    all_ok = all(d["holds"] for d in ineq) and data.v0_sum_zero
    float_rigorous = all(d.get("rigorous", True) for d in ineq if "dim" in d)
    if not all_ok:
        verdict = "fails"
    elif data.k_m_rigorous and float_rigorous:
        verdict = "certified (tight)"
    else:
        verdict = "validated (tight)"
        if not data.k_m_rigorous:
            notes.append("validated, not certified: the Property 3 bounds k_mlow = "
                         f"{data.k_m_low.min():.6g}, k_mbar = {data.k_m_bar.max():.6g} come from {data.k_m_source}")
    km = {"low": data.k_m_low.tolist(), "bar": data.k_m_bar.tolist(), "source": data.k_m_source,
          "rigorous": data.k_m_rigorous}
    return TightCertificate(system.scenario.name, gains, prm, constants_of(data, gains, prm), ineq, km, verdict,
                            tuple(notes))


def tighten_rho(data: TightData, gains: Gains, prm: TightParams) -> TightParams:
    """Replace rho by the smallest value the U-layer LMIs allow for the stored P and a_1 (a
    generalised eigenvalue), plus a relative 1e-5: the stored kappa is then tight."""
    kmin = u_gain_min(data, gains, prm)
    if not math.isfinite(kmin):
        return prm
    rho = kmin * (1 + 1e-5) / (prm.alpha1 * prm.alpha2) + 1e-300
    return replace(prm, rho=min(prm.rho, rho))


def certificate_for_gains(system: NetworkedSystem, gains: Gains, data: TightData | None = None,
                          evals: int = 40) -> TightCertificate:
    """A tight certificate for given uniform gains (the user's own): for each (alpha_1, alpha_2)
    the least rho with k2_min(rho) <= min_i k2^i (bisection; k2_min is the minimising SDP, which
    is monotone in rho), Nelder-Mead on the pair, then the final certificate as in the design."""
    from scipy.optimize import minimize

    data = data or tight_data(system)
    if not (np.all(gains.k1 == gains.k1[0]) and np.all(gains.k2 == gains.k2[0])):
        raise ComputationError("the tight certificate for given gains needs uniform k1 and k2")
    sdp = make_sdp(data, fixed_k2=False)
    amax = alpha1_max(data, gains.c, gains.iota)
    sig_cap = float(np.min(gains.sigma)) * (2 - EPS_THETA)
    if amax <= 0:
        raise ComputationError(f"no U-layer rate: c = {gains.c:.6g} is too small for iota b~ = "
                               f"{gains.iota * data.b_tilde:.6g} (alpha_1 max {amax:.4g} <= 0)")
    k2 = float(np.min(gains.k2))
    found = {}

    def ok(a1, a2, rho):
        r = sdp.solve(gains.c, gains.iota, gains.k1, a1, a2, rho)
        return r if (r.params is not None and r.value <= k2) else None

    def best_rho(x):
        f1, f2 = 1 / (1 + math.exp(-x[0])), 1 / (1 + math.exp(-x[1]))
        a1, a2 = f1 * amax, f2 * sig_cap
        hi = 0.999
        r0 = sdp.solve(gains.c, gains.iota, gains.k1, a1, a2, hi)
        if r0.params is None:
            return 10.0
        if r0.value > k2:          # infeasible: a smooth measure of how far (k2 needed / k2 given)
            return 1.0 + math.log(r0.value / k2)
        r, lo = r0, 0.0
        for _ in range(12):
            mid = (lo + hi) / 2
            rm = ok(a1, a2, mid)
            if rm is not None:
                hi, r = mid, rm
            else:
                lo = mid
        if hi < found.get("rho", math.inf):
            found.update(rho=hi, a1=a1, a2=a2, res=r)
        return hi

    # start: the best point of a coarse grid of rate fractions (a cheap measure: k2 needed at rho ~ 1)
    grid = [(f1, f2) for f1 in (0.5, 0.8, 0.95) for f2 in (0.3, 0.6, 0.9, 0.98)]

    def measure(f1, f2):
        r0 = sdp.solve(gains.c, gains.iota, gains.k1, f1 * amax, f2 * sig_cap, 0.999)
        return math.inf if r0.params is None else r0.value / k2

    f1, f2 = min(grid, key=lambda p: measure(*p))
    x0 = [math.log(f1 / (1 - f1)), math.log(f2 / (1 - f2))]
    minimize(best_rho, x0, method="Nelder-Mead", options={"maxfev": evals, "xatol": 1e-2, "fatol": 1e-4,
                                                          "initial_simplex": np.array(x0) + np.array(
                                                              [[0, 0], [0.4, 0], [0, 0.4]])})
    if "res" not in found:
        raise ComputationError("no tight certificate found for these gains: the joint LMI is infeasible with "
                               "l1 l2 < 1 for every (alpha_1, alpha_2) tried")
    return _final_certificate(system, data, gains, found["a1"], found["a2"], found["rho"], found["res"])


def _final_certificate(system, data, gains, al1, al2, rho, res: SdpResult) -> TightCertificate:
    """The certificate of final gains at fixed rates: the largest margin (up to 1e-3), with a_2
    chosen so that P is of order 1e2..1e4 (better conditioned), then rho tightened; falls back
    to the minimising solution ``res`` if no candidate passes the re-check."""
    Pn = max(1.0, float(np.linalg.norm(res.params.P)))
    fsdp = make_sdp(data, fixed_k2=True, s=1e-3)
    for f in (300.0, 3000.0, 30.0, 30000.0):
        r = fsdp.solve(gains.c, gains.iota, gains.k1, al1, al2, rho, gains.k2, a2=f / Pn)
        if r.params is None:
            continue
        prm = tighten_rho(data, gains, r.params)
        if evaluate(system, gains, prm, data, exact=False).holds:   # float screen, then the real check
            cand = evaluate(system, gains, prm, data, with_matrix=True)
            if cand.holds:
                return cand
    return evaluate(system, gains, tighten_rho(data, gains, res.params), data, with_matrix=True)


def alpha1_max(data: TightData, c: float, iota: float) -> float:
    """Largest rate any quadratic U_P can have: 2 (c * min_k decay of c A0 on psi_1 = 0 - iota b~)."""
    _, Ar, _, _, _ = _reduced(data)
    lam = -float(np.max(np.linalg.eigvals(Ar).real))
    return 2 * (c * lam - iota * data.b_tilde)


# --------------------------------------------------------------- design
@dataclass(frozen=True)
class TightDesign:
    """Designed gains with their tight certificate and the search report."""

    gains: Gains
    certificate: TightCertificate
    search: dict

    def to_dict(self) -> dict:
        g = self.gains
        return {"certificate_kind": "tight",
                "gains": {"c": g.c, "iota": g.iota, "c_star": self.certificate.constants["c_star"],
                          "k1": g.k1.tolist(), "k2": g.k2.tolist(), "sigma": g.sigma.tolist()},
                "verdict": self.certificate.verdict, "certified": self.certificate.verdict.startswith("certified"),
                "constants": self.certificate.constants,
                "inequalities": self.certificate.to_dict(with_matrices=False)["inequalities"],
                "k_m": self.certificate.k_m, "notes": list(self.certificate.notes), "solver": self.search}


def design_tight(system: NetworkedSystem, margin: float = 0.01, iota: float | None = None,
                 evals: int = 150, progress=None) -> TightDesign:
    """Minimise max_i k2^i subject to the tight certificate (uniform gains), over c, k1 and the
    rates alpha_1, alpha_2 (Nelder-Mead in logarithms; for each point one SDP gives the least k2).
    The returned gains carry the relative ``margin`` on k2 and sigma and rho = 1 / (1 + margin)."""
    from scipy.optimize import minimize

    t0 = time.perf_counter()
    data = tight_data(system)
    if iota is None:
        iota = max(2 * (1 + margin), system.gains.iota)
    rho = 1 / (1 + margin)
    sdp = make_sdp(data, fixed_k2=False)
    _, Ar, _, _, _ = _reduced(data)
    lam_slow = -float(np.max(np.linalg.eigvals(Ar).real))
    lh_max = float(np.linalg.eigvalsh(data.L + np.diag(data.h)).max())
    bt = data.b_tilde
    n_eval = [0]
    best = {"k2": math.inf}

    def unpack(x):
        c = math.exp(x[0])
        k1 = math.exp(x[1])
        f1 = 1 / (1 + math.exp(-x[2]))
        al2 = math.exp(x[3])
        return c, k1, f1, al2

    def f(x):
        c, k1, f1, al2 = unpack(x)
        amax = 2 * (c * lam_slow - iota * bt)
        n_eval[0] += 1
        if progress:
            progress()
        if amax <= 0 or not (1e-6 < c < 1e6 and k1 < 1e9 and al2 < 1e9):
            return 100.0
        r = sdp.solve(c, iota, k1, f1 * amax, al2, rho)
        if r.params is None or not math.isfinite(r.value) or r.value <= 0:
            return 60.0 + 0.01 * abs(x[1])
        k2 = float(r.value)
        if k2 < best["k2"]:
            best.update(k2=k2, x=np.array(x), res=r)
        return math.log(k2)

    # start: the best point of a coarse scan (c a multiple of the least c with a U-layer rate)
    x0, f0 = None, math.inf
    for cm in (1.5, 3.0):
        c0 = cm * iota * bt / lam_slow
        for mult in (10, 20, 40, 80, 160, 320, 640):
            k1_0 = mult * c0 * lh_max / 2
            for f1 in (0.6, 0.85):
                for fr in (0.1, 0.3, 0.6):
                    xs = np.array([math.log(c0), math.log(k1_0), math.log(f1 / (1 - f1)), math.log(fr * k1_0)])
                    v = f(xs)
                    if v < min(f0, 50):
                        x0, f0 = xs, v
    if x0 is None:
        raise ComputationError("tight design: no feasible starting point found (the joint LMI is infeasible "
                               "for every trial c, k1, alpha_1, alpha_2)")
    res = minimize(f, x0, method="Nelder-Mead", options={"maxfev": evals, "xatol": 1e-3, "fatol": 1e-4,
                                                         "initial_simplex": x0 + np.vstack(
                                                             [np.zeros(4), 0.3 * np.eye(4)])})
    c, k1, f1, al2 = unpack(best["x"])
    amax = 2 * (c * lam_slow - iota * bt)
    al1 = f1 * amax
    k2 = best["k2"] * (1 + margin)
    sigma = max(bt, al2 / (2 - EPS_THETA)) * (1 + margin)
    N = data.N
    gains = Gains(c, iota, np.full(N, k1), np.full(N, k2), np.full(N, sigma))
    cert = _final_certificate(system, data, gains, al1, al2, rho, best["res"])
    search = {"method": "Nelder-Mead over (log c, log k1, alpha_1 / alpha_1max, log alpha_2); one SDP "
                        "(cvxpy + Clarabel) per point gives the least k2",
              "sdp": type(sdp).__name__, "evaluations": n_eval[0], "k2_min": best["k2"], "margin": margin,
              "rho_design": rho, "alpha1": al1, "alpha2": al2, "alpha1_max": amax,
              "nelder_mead": str(res.message), "wall_s": time.perf_counter() - t0}
    if not cert.holds:
        raise ComputationError("tight design: the certificate of the designed gains fails its own re-check "
                               f"({', '.join(d['name'] for d in cert.inequalities if not d['holds'])})",
                               partial=TightDesign(gains, cert, search))
    return TightDesign(gains, cert, search)


# --------------------------------------------------------------- certificate files
def read_certificate(path: str | Path, N: int) -> tuple[dict, TightParams]:
    """Parse CERT.json; bad input is a ScenarioError naming the file and the key."""
    path = str(path)
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(path, "<file>", "an existing certificate file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ScenarioError(path, "<file>", "a JSON certificate written by dptco design --write-certificate",
                            str(exc).splitlines()[0]) from None
    if not isinstance(doc, dict) or doc.get("kind") != "tight":
        raise ScenarioError(path, "kind", '"tight"', doc.get("kind") if isinstance(doc, dict) else type(doc).__name__)

    def arr(key, shape, sub=None):
        src = doc.get(sub, {}) if sub else doc
        name = f"{sub}.{key}" if sub else key
        if not isinstance(src, dict) or key not in src:
            raise ScenarioError(path, name, f"an array of shape {shape}")
        try:
            a = np.array(src[key], dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(path, name, f"numbers in an array of shape {shape}", src[key]) from None
        if a.shape != shape or not np.all(np.isfinite(a)):
            raise ScenarioError(path, name, f"finite numbers in an array of shape {shape} (N = {N} agents)",
                                f"shape {a.shape}")
        return a

    P = arr("P", (2 * N, 2 * N))
    if not np.allclose(P, P.T, rtol=0, atol=0):
        P = (P + P.T) / 2   # the checker uses the symmetric part (the quadratic form is the same)
    a1 = arr("a1", (N,), "weights")
    tau = arr("tau", (N,), "weights")
    a2 = float(arr("a2", (), "weights"))
    eps_t = float(arr("eps_theta", (), "weights"))
    al1 = float(arr("alpha1", (), "rates"))
    al2 = float(arr("alpha2", (), "rates"))
    rho = float(arr("rho", (), "rates"))
    return doc, TightParams(P, a1, a2, tau, al1, al2, rho, eps_t)


def write_certificate(cert: TightCertificate, path: str | Path) -> None:
    from .jsonio import dumps

    Path(path).write_text(dumps(cert.to_dict()) + "\n", encoding="utf-8")


def check_certificate(system: NetworkedSystem, cert_path: str | Path) -> tuple[TightCertificate, list[str]]:
    """Re-verify a stored certificate for the scenario's gains with this module's own matrices
    (NumPy eigenvalues and, for small N, exact rational arithmetic); the SDP is not consulted."""
    doc, prm = read_certificate(cert_path, system.N)
    gains = system.gains
    notes = []
    g = doc.get("gains", {})
    try:
        same = (abs(float(g["c"]) - gains.c) == 0 and abs(float(g["iota"]) - gains.iota) == 0
                and np.array_equal(np.array(g["k1"], float), gains.k1)
                and np.array_equal(np.array(g["k2"], float), gains.k2)
                and np.array_equal(np.array(g["sigma"], float), gains.sigma))
    except (KeyError, TypeError, ValueError):
        same = False
    if not same:
        notes.append("the scenario's gains differ from the gains stored in the certificate; "
                     "the scenario's gains are checked")
    cert = evaluate(system, gains, prm)
    return cert, notes


def format_check(cert: TightCertificate, notes=()) -> str:
    lines = [f"Tight certificate for {cert.scenario}"]
    lines.append(f"  {'inequality':<17}{'holds':<7}{'margin':>13}{'rounding bd':>13}  checked by")
    for d in cert.inequalities:
        rb = f"{d['rounding_bound']:.3g}" if "rounding_bound" in d else "-"
        lines.append(f"  {d['name']:<17}{'yes' if d['holds'] else 'NO':<7}{d['margin']:>13.6g}{rb:>13}  "
                     f"{d.get('checked_by', 'scalar')}")
    c = cert.constants
    lines.append(f"  c*_P = alpha_1 = {c['c_star']:.6g}, k~ = alpha_2 = {c['k_tilde']:.6g}, "
                 f"c_Delta = {c['c_Delta']:.6g}, l1 = {c['l1']:.6g}, l2 = {c['l2']:.6g}, l1 l2 = {c['l1_l2']:.6g}")
    lines.append(f"  Property 3 bounds used: k_mlow = {min(cert.k_m['low']):.6g}, k_mbar = {max(cert.k_m['bar']):.6g} "
                 f"({cert.k_m['source']})")
    for n in list(cert.notes) + list(notes):
        lines.append(f"  note: {n}")
    failing = [d for d in cert.inequalities if not d["holds"]]
    if failing:
        d = failing[0]
        lines.append(f"FAILS: {d['name']} ({d['rule']}), margin {d['margin']:.6g}")
    else:
        lines.append(cert.verdict.upper())
    return "\n".join(lines)


# --------------------------------------------------------------- CLI verbs
def _load(path: str) -> NetworkedSystem:
    from .scenario import load_scenario
    from .system import build_system

    return build_system(load_scenario(path))


def _print_json(doc) -> None:
    from .jsonio import dumps

    sys.stdout.write(dumps(doc) + "\n")


def cmd_check_certificate(args) -> int:
    """``dptco check-certificate SCENARIO CERT.json [--json]``: exit 0 if every inequality holds,
    1 naming the first failing one, 2 on bad input."""
    system = _load(args.scenario)
    cert, notes = check_certificate(system, args.certificate)
    if args.json:
        doc = cert.to_dict(with_matrices=False)
        doc["notes"] = list(cert.notes) + notes
        doc["holds"] = cert.holds
        _print_json(doc)
    else:
        print(format_check(cert, notes))
    if not cert.holds:
        d = next(d for d in cert.inequalities if not d["holds"])
        print(f"failed: inequality {d['name']} does not hold (margin {d['margin']:.6g})", file=sys.stderr)
        return 1
    return 0


def cmd_design_tight(args) -> int:
    """``dptco design SCENARIO --certificate tight [--write OUT.toml] [--write-certificate CERT.json]``."""
    from .cli import print_gains, write_designed_scenario

    if args.certificate != "tight":
        raise ScenarioError("<command line>", "--write-certificate", "--certificate tight as well "
                            "(only the tight design writes a certificate)")
    if args.iota is not None and args.iota <= 2.0:
        raise ScenarioError("<command line>", "--iota", "a value > 2 (DC1)", args.iota)
    if not 0 < args.margin < 10:
        raise ScenarioError("<command line>", "--margin", "a relative margin in (0, 10)", args.margin)
    if args.objective not in ("k2",):
        raise ScenarioError("<command line>", "--objective", "k2 with --certificate tight", args.objective)
    system = _load(args.scenario)
    result = design_tight(system, margin=args.margin, iota=args.iota)
    if args.write:
        write_designed_scenario(system.scenario, result, args.write)
    if getattr(args, "write_certificate", None):
        write_certificate(result.certificate, args.write_certificate)
    if args.json:
        _print_json(result.to_dict())
    else:
        g = result.gains
        print(f"Designed gains for {system.scenario.name} on the tight certificate "
              f"(objective: smallest max k2, margin {args.margin})")
        print_gains(g, f"c*_P = alpha_1 = {result.certificate.constants['c_star']:.6g}")
        print(f"  search: {result.search['evaluations']} SDPs ({result.search['sdp']}), "
              f"{result.search['wall_s']:.1f} s")
        print()
        print(format_check(result.certificate))
        from .verify import verdict_lines, verify

        print("the same gains under the closed-form DC1-DC4 (docs/certificate.md):")
        for line in verdict_lines(verify(system, g)):
            print(f"  {line}")
        if args.write:
            print(f"\nwrote {args.write}")
        if getattr(args, "write_certificate", None):
            print(f"wrote {args.write_certificate}")
    return 0


def cmd_certify_tight(args, system=None) -> int:
    """``dptco certify SCENARIO --certificate tight``: certify's report with the frontier ratio
    computed against the tight design instead of the default one."""
    from .certify import GAIN_NAMES, certify, write_report

    which = tuple(x.strip() for x in args.frontier_gains.split(",") if x.strip())
    if not which or set(which) - set(GAIN_NAMES):
        raise ScenarioError("<command line>", "--frontier-gains",
                            f"a comma-separated subset of {', '.join(GAIN_NAMES)}", args.frontier_gains)
    system = system or _load(args.scenario)
    td = design_tight(system)
    report = certify(system, frontier_gains=which, progress=not args.quiet and not args.json, designed=td.gains)
    report.design = {"certificate": "tight", **td.to_dict()}
    try:
        own = certificate_for_gains(system, system.gains)
        report.design["scenario_gains"] = {"verdict": own.verdict, "l1_l2": own.constants["l1_l2"]}
    except ComputationError as exc:
        report.design["scenario_gains"] = {"verdict": "no tight certificate", "reason": exc.reason}
    if args.out:
        write_report(report, system, Path(args.out))
    if args.json:
        _print_json(report.to_dict() | {"design": report.design})
    else:
        print(report.summary_text())
        print(f"tight design: {td.certificate.verdict}; l1 l2 = {td.certificate.constants['l1_l2']:.4g}")
        sg = report.design["scenario_gains"]
        print(f"scenario gains on the tight certificate: {sg['verdict']}"
              + (f", l1 l2 = {sg['l1_l2']:.4g}" if "l1_l2" in sg else f" ({sg['reason']})"))
        if args.out:
            print(f"report written to {Path(args.out) / 'report.md'}")
    return 0


# --------------------------------------------------------------- falsifier
def tight_lyapunov(system: NetworkedSystem, gains: Gains, prm: TightParams):
    """U_P and W_a with their mu-clock derivatives along the closed loop (closed_loop.py's scaled
    vector field, positions q free), in the form lyapunov.falsify expects: outputs ``dU``,
    ``rhs_U`` (eq:dot_U: -alpha_1 U_P + kappa e~_s1' A_1 e~_s1) and ``dW``, ``rhs_W``
    (eq:dot_W': -alpha_2 W_a + U_P + a_2 sum_i sigma^i ||theta^i||^2 / (2 eps_theta))."""
    import casadi as ca

    from .closed_loop import ClosedLoop
    from .lyapunov import LyapunovConstants, LyapunovFunctions

    cl = ClosedLoop(system, gains)
    n = system.n
    const = LyapunovConstants(c_star=prm.alpha1, c_Delta=prm.kappa, c_s=1.0, k_tilde=prm.alpha2, delta=0.0,
                              delta_bar=0.0, delta_low=0.0, eps_bar=0.0, eps_low=0.0,
                              sigma_max=float(np.max(gains.sigma)), theta_norm2=float(np.sum(system.theta**2)))

    class _Tight(LyapunovFunctions):
        def __init__(self):
            super().__init__(cl, const)

        @property
        def functions(self):
            if getattr(self, "_fns", None) is not None:
                return self._fns
            X, q = self._syms
            sl = self.sl
            F, dq = self.cl.scaled_free_q(X, q)
            Pn = ca.DM(np.kron(prm.P, np.eye(n)))
            er = ca.vertcat(X[sl["e_varpi"]], X[sl["e_v"]])
            U = ca.bilin(Pn, er, er)
            e1, e2 = X[sl["e_s1"]], X[sl["e_s2"]]
            A1 = ca.DM(np.repeat(prm.a1, n))
            th_true = ca.DM(system.theta.ravel())
            tt = th_true - X[sl["theta_hat"]]
            W = ca.dot(A1 * e1, e1) + prm.a2 * ca.sumsqr(tt) / 2
            for i in range(self.N):
                qi = q[i * n:(i + 1) * n]
                e2i = e2[i * n:(i + 1) * n]
                W += prm.a2 * ca.bilin(self.cl._M(qi, ca.DM(system.theta[i])), e2i, e2i)
            def dd(f):
                return ca.jtimes(f, X, F) + ca.jtimes(f, q, dq)
            dU, dW = dd(U), dd(W)
            rhs_U = -prm.alpha1 * U + prm.kappa * ca.dot(A1 * e1, e1)
            dist = prm.a2 * float(np.sum(gains.sigma * np.sum(system.theta**2, axis=1))) / (2 * prm.eps_theta)
            rhs_W = -prm.alpha2 * W + U + dist
            self._fns = ca.Function("tight_lyapunov", [X, q], [U, W, dU, dW, rhs_U, rhs_W], ["X", "q"],
                                    ["U", "W", "dU", "dW", "rhs_U", "rhs_W"])
            return self._fns

    return _Tight()
