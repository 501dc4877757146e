"""Local objectives f^i (eq:opti-prob), their constants rho_c, varrho_c (Assumption 3) and z*.

Source seeking in the optimisation coordinates ``ybar^i = y^i - omega^i``:
``f^i(ybar) = s1^i ||ybar + omega^i - d*||^2 + s2^i ||ybar + omega^i - y^i(t0)||^2``,
so ``grad f^i = 2 (s1^i + s2^i) ybar + 2 (s1^i (omega^i - d*) + s2^i (omega^i - y^i(t0)))``
and ``rho_c^i = varrho_c^i = 2 (s1^i + s2^i)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import ComputationError, ScenarioError
from .solvers import ipopt_options


@dataclass(frozen=True)
class SourceSeeking:
    """The paper's local objectives, one per agent (arrays have one row per agent)."""

    s1: np.ndarray        # (N,)
    s2: np.ndarray        # (N,)
    source: np.ndarray    # (n,)
    offsets: np.ndarray   # (N, n) formation omega^i
    y0: np.ndarray        # (N, n) initial physical positions

    @property
    def n_agents(self) -> int:
        return len(self.s1)

    @property
    def n(self) -> int:
        return len(self.source)

    # Assumption 3 ------------------------------------------------------
    @property
    def rho_c_per_agent(self) -> np.ndarray:
        """Strong convexity constant of each f^i: smallest Hessian eigenvalue 2 (s1 + s2)."""
        return 2.0 * (self.s1 + self.s2)

    @property
    def varrho_c_per_agent(self) -> np.ndarray:
        """Lipschitz constant of each gradient: largest Hessian eigenvalue 2 (s1 + s2)."""
        return 2.0 * (self.s1 + self.s2)

    @property
    def rho_c(self) -> float:
        """Network value: min over agents (remark after Assumption 3)."""
        return float(self.rho_c_per_agent.min())

    @property
    def varrho_c(self) -> float:
        """Network value: max over agents."""
        return float(self.varrho_c_per_agent.max())

    # values ------------------------------------------------------------
    def _linear_term(self) -> np.ndarray:
        return 2.0 * (self.s1[:, None] * (self.offsets - self.source[None, :])
                      + self.s2[:, None] * (self.offsets - self.y0))

    def hessians(self) -> np.ndarray:
        """(N, n, n) constant Hessians 2 (s1 + s2) I."""
        return (2.0 * (self.s1 + self.s2))[:, None, None] * np.eye(self.n)[None, :, :]

    def gradient(self, ybar: np.ndarray) -> np.ndarray:
        """(N, n) measured gradients at ybar."""
        return (2.0 * (self.s1 + self.s2))[:, None] * ybar + self._linear_term()

    def value(self, ybar: np.ndarray) -> np.ndarray:
        d = ybar + self.offsets
        return (self.s1 * np.sum((d - self.source) ** 2, axis=1)
                + self.s2 * np.sum((d - self.y0) ** 2, axis=1))

    def casadi_gradient(self, i: int, ybar):
        """grad f^i(ybar) as a CasADi expression."""
        return 2.0 * (self.s1[i] + self.s2[i]) * ybar + ca.DM(self._linear_term()[i])

    def casadi_gradient_difference(self, i: int, x, ybar_ref=None):
        """grad f^i(z* + x) - grad f^i(z*) without cancellation: the Hessian integrated along
        the segment; for these quadratics exactly ``H^i x`` (docs/numerics.md)."""
        return 2.0 * (self.s1[i] + self.s2[i]) * x

    # optimum -----------------------------------------------------------
    def optimum(self) -> np.ndarray:
        """z* of (eq:opti_problem) in ybar coordinates: sum_i grad f^i(z*) = 0 (closed form)."""
        return -self._linear_term().sum(axis=0) / (2.0 * (self.s1 + self.s2)).sum()

    def optimum_ipopt(self) -> np.ndarray:
        """z* by Ipopt on sum_i f^i(z): an independent route used to cross-check the closed form."""
        z = ca.MX.sym("z", self.n)
        total = 0
        for i in range(self.n_agents):
            d = z + ca.DM(self.offsets[i])
            total += self.s1[i] * ca.sumsqr(d - ca.DM(self.source)) + self.s2[i] * ca.sumsqr(d - ca.DM(self.y0[i]))
        solver = ca.nlpsol("zstar", "ipopt", {"x": z, "f": total}, ipopt_options(1e-14))
        sol = solver(x0=np.zeros(self.n))
        status = solver.stats()["return_status"]
        if not solver.stats()["success"]:
            raise ComputationError(f"Ipopt failed to find z*: {status}")
        return np.asarray(sol["x"]).ravel()


def objective_from_scenario(sc) -> SourceSeeking:
    spec = sc.objective
    s1, s2 = np.array(spec.s1), np.array(spec.s2)
    bad = np.nonzero(s1 + s2 <= 0)[0]
    if bad.size:
        raise ScenarioError(sc.path, "objective.s1",
                            f"s1 + s2 > 0 for every agent (Assumption 3); agents {bad.tolist()} fail")
    return SourceSeeking(s1, s2, np.array(spec.source, dtype=float), np.array(spec.offsets, dtype=float),
                         np.array(sc.initial.y, dtype=float))
