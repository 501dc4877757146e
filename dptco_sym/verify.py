"""Design constants (eq:delta, eq:c-delta), DC1-DC4 and the small-gain certificate (Theorem 1).

Every condition is reported with whether it holds, the required and actual
values, their ratio and, for failures, the orders of magnitude missing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from .system import Gains, NetworkedSystem


@dataclass(frozen=True)
class ProblemConstants:
    """Gain-independent constants of a networked system."""

    lambda_2: float
    lambda_N: float
    rho_c: float
    varrho_c: float
    b: float
    b_prime: float
    b_tilde: float
    k_m_low: np.ndarray
    k_m_bar: np.ndarray

    @property
    def delta(self) -> float:
        """delta = max{4 / lambda_2, (4 varrho_c^2 + 1) / rho_c} (eq:delta)."""
        return max(4.0 / self.lambda_2, (4.0 * self.varrho_c**2 + 1.0) / self.rho_c)

    @property
    def delta_bar(self) -> float:
        return self.delta * max(1.0, 1.0 / self.lambda_2) / 2.0 + 0.5

    @property
    def delta_low(self) -> float:
        return self.delta * min(1.0, 1.0 / self.lambda_N) / 2.0

    @property
    def eps_bar(self) -> float:
        return max(1.0, float(np.max(self.k_m_bar)))

    @property
    def eps_low(self) -> float:
        return min(1.0, float(np.min(self.k_m_low)))

    @property
    def A(self) -> float:
        """c_Delta / c (eq:c-delta)."""
        d, r, v, l2, lN = self.delta, self.rho_c, self.varrho_c, self.lambda_2, self.lambda_N
        return v**2 * d / (2 * r) + lN**2 * d / (2 * l2) + 2 * d**2 + v**2 / (2 * r) + 2 * v**2

    @property
    def B(self) -> float:
        """c_s / (4 c^2) (eq:c-delta)."""
        return (2 * self.lambda_N + self.varrho_c + 1) ** 2

    def c_of(self, c_star: float, iota: float) -> float:
        """DC2: c = 2 delta_bar c* + 4 iota b~ + 4 delta_bar iota b~ (eq:c)."""
        return 2 * self.delta_bar * c_star + 4 * iota * self.b_tilde * (1 + self.delta_bar)

    def c_star_of(self, c: float, iota: float) -> float:
        """The c* implied by c (NOTES.md point 7)."""
        return (c - 4 * iota * self.b_tilde - 4 * self.delta_bar * iota * self.b_tilde) / (2 * self.delta_bar)

    def c_Delta(self, c: float) -> float:
        return c * self.A

    def c_s(self, c: float) -> float:
        return 4 * c**2 * self.B


def k2_star_exact(k1, k2, k_m_bar) -> np.ndarray:
    """k2^{i,*} = k2^i - (k1^i)^2 (k_mbar^i)^2 / 2 - 1/2 (eq:k-1) in exact rational arithmetic.

    For long cycles k2 ~ 1e37 while k2* ~ 1e19: in floating point the subtraction returns rounding
    noise, so DC4 is checked on the exact values of the given floats."""
    out = []
    for a, b, m in zip(np.atleast_1d(k1), np.atleast_1d(k2), np.atleast_1d(k_m_bar)):
        fa, fm = Fraction(float(a)), Fraction(float(m))
        out.append(float(Fraction(float(b)) - fa * fa * fm * fm / 2 - Fraction(1, 2)))
    return np.array(out)


def problem_constants(system: NetworkedSystem) -> ProblemConstants:
    sch = system.schedule
    return ProblemConstants(
        lambda_2=system.graph.lambda_2, lambda_N=system.graph.lambda_N,
        rho_c=system.objective.rho_c, varrho_c=system.objective.varrho_c,
        b=sch.b, b_prime=sch.b_prime, b_tilde=sch.b_tilde,
        k_m_low=system.k_m_low, k_m_bar=system.k_m_bar,
    )


def _num(x) -> float | None:
    """JSON-safe float: None for nan/inf."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _cond(holds: bool, required, actual, **extra) -> dict:
    ratio = None
    if required is not None and actual is not None and required not in (0,) and math.isfinite(required):
        ratio = actual / required
    doc = {"holds": bool(holds), "required": _num(required), "actual": _num(actual), "ratio": _num(ratio)}
    if not holds and ratio is not None and ratio > 0:
        doc["orders_of_magnitude_short"] = _num(-math.log10(ratio)) if ratio < 1 else 0.0
    doc.update(extra)
    return doc


@dataclass(frozen=True)
class Verification:
    """Result of :func:`verify`: the CONTRACT.md ``verify --json`` document and its parts."""

    constants: dict
    conditions: dict
    certified: bool

    def to_dict(self) -> dict:
        return {"constants": self.constants, "conditions": self.conditions, "certified": self.certified}


def verify_gains(pc: ProblemConstants, g: Gains) -> Verification:
    """Check DC1-DC4 and (eq:k), (eq:O_s) for gains ``g`` (NOTES.md points 3, 7, 8)."""
    bt = pc.b_tilde
    c_star = pc.c_star_of(g.c, g.iota)
    cD, cs = pc.c_Delta(g.c), pc.c_s(g.c)
    dl = pc.delta_low
    k1_star = g.k1 - bt * g.iota - 1.0
    k2_star = k2_star_exact(g.k1, g.k2, pc.k_m_bar)
    constants = {
        "lambda_2": pc.lambda_2, "lambda_N": pc.lambda_N, "rho_c": pc.rho_c, "varrho_c": pc.varrho_c,
        "b": pc.b, "b_prime": pc.b_prime, "b_tilde": bt,
        "k_m_low": [float(x) for x in pc.k_m_low], "k_m_bar": [float(x) for x in pc.k_m_bar],
        "delta": pc.delta, "delta_bar": pc.delta_bar, "delta_low": dl,
        "eps_bar": pc.eps_bar, "eps_low": pc.eps_low,
        "c_star": c_star, "c_Delta": cD, "c_s": cs,
    }
    conds: dict = {}
    conds["DC1"] = _cond(g.iota > 2.0, 2.0, g.iota, rule="iota > 2")
    c_min = 4 * g.iota * bt * (1 + pc.delta_bar)
    conds["DC2"] = _cond(c_star > 0, c_min, g.c, c_star=c_star,
                         rule="c = 2 delta_bar c* + 4 iota b~ (1 + delta_bar) with c* > 0, i.e. c > 4 iota b~ (1 + delta_bar)")
    k_tilde1 = 2 * k1_star.min() - cs
    k_tilde2 = 2 * float(np.min(k2_star / pc.k_m_bar))
    k_tilde = min(k_tilde1, k_tilde2, float(g.sigma.min()))
    if c_star <= 0:
        why = f"c* = {c_star:.6g} <= 0 (DC2 fails), so the bounds involving c_Delta c_s / c* are undefined"
        conds["DC3"] = {"holds": False, "required": None, "actual": _num(g.sigma.min()), "ratio": None,
                        "reason": why}
        conds["DC4"] = {"holds": False, "required": None, "actual": None, "ratio": None, "reason": why,
                        "k1_star": [float(x) for x in k1_star], "k2_star": [float(x) for x in k2_star]}
        conds["small_gain"] = {"holds": False, "l1": _num(cD / k_tilde) if k_tilde > 0 else None, "l2": None,
                               "k_tilde": k_tilde, "k_tilde_1": k_tilde1, "k_tilde_2": k_tilde2,
                               "l1_l2": None, "reason": why}
        return Verification(constants, conds, False)
    Q = cD * cs / (c_star * dl)
    sigma_req = max(bt, Q)
    conds["DC3"] = _cond(g.sigma.min() > sigma_req, sigma_req, g.sigma.min(),
                         rule="sigma_min > max{b~, c_Delta c_s / (c* delta_low)}")
    k1_bound = cs * (cD / (c_star * dl) + 1) / 2.0
    k2_bound = cD * cs * pc.k_m_bar / (2 * c_star * dl)
    k1_ok = k1_star.min() > k1_bound
    k2_ok = bool(np.all(k2_star > k2_bound))
    k1_required = k1_bound + bt * g.iota + 1.0
    k2_required = k2_bound + g.k1**2 * pc.k_m_bar**2 / 2.0 + 0.5
    worst = int(np.argmin(k2_star / k2_bound))
    dc4 = _cond(k1_ok and k2_ok, float(k2_required[worst]), float(g.k2[worst]),
                rule="min_i k1^{i,*} > c_s (c_Delta / (c* delta_low) + 1) / 2 and "
                     "k2^{i,*} > c_Delta c_s k_mbar^i / (2 c* delta_low)")
    dc4.update({
        "k1": _cond(k1_ok, k1_required, float(g.k1.min())),
        "k2": [_cond(bool(k2_star[i] > k2_bound[i]), float(k2_required[i]), float(g.k2[i]))
               for i in range(len(g.k2))],
        "k1_star": [float(x) for x in k1_star], "k1_star_bound": k1_bound,
        "k2_star": [float(x) for x in k2_star], "k2_star_bound": [float(x) for x in k2_bound],
    })
    conds["DC4"] = dc4
    l2 = cs / (c_star * dl)
    if k_tilde > 0:
        l1 = cD / k_tilde
        l12 = l1 * l2
        O_s = min(c_star, k_tilde) > 0
        sg = {"holds": bool(l12 < 1 and O_s), "l1": l1, "l2": l2, "k_tilde": k_tilde,
              "k_tilde_1": float(k_tilde1), "k_tilde_2": k_tilde2, "l1_l2": l12,
              "eq_k": {"holds": bool(l12 < 1), "required": 1.0, "actual": l12},
              "eq_O_s": {"holds": bool(O_s), "sup_ratio": 2.0 / min(c_star, k_tilde)}}
    else:
        sg = {"holds": False, "l1": None, "l2": l2, "k_tilde": k_tilde, "k_tilde_1": k_tilde1,
              "k_tilde_2": k_tilde2, "l1_l2": None,
              "reason": f"k_tilde = {k_tilde:.6g} <= 0: the e_s' subsystem has no prescribed-time convergent gain"}
    conds["small_gain"] = sg
    certified = all(conds[k]["holds"] for k in ("DC1", "DC2", "DC3", "DC4", "small_gain"))
    return Verification(constants, conds, certified)


def verify(system: NetworkedSystem, gains: Gains | None = None) -> Verification:
    """Constants and DC1-DC4 of a scenario for its own gains (or ``gains``)."""
    return verify_gains(problem_constants(system), gains or system.gains)


def format_table(v: Verification) -> str:
    """A readable summary for the terminal."""
    c = v.constants
    lines = ["Design constants"]
    for key in ("lambda_2", "lambda_N", "rho_c", "varrho_c", "b", "b_prime", "b_tilde", "delta",
                "delta_bar", "delta_low", "eps_bar", "eps_low", "c_star", "c_Delta", "c_s"):
        lines.append(f"  {key:<10} {c[key]:.6g}")
    lines.append(f"  {'k_m_low':<10} {', '.join(f'{x:.5g}' for x in c['k_m_low'])}")
    lines.append(f"  {'k_m_bar':<10} {', '.join(f'{x:.5g}' for x in c['k_m_bar'])}")
    lines.append("")
    lines.append(f"  {'condition':<11}{'holds':<7}{'required':>13}{'actual':>13}{'ratio':>11}  note")
    for name, d in v.conditions.items():
        req = "-" if d.get("required") is None else f"{d['required']:.4g}"
        act = "-" if d.get("actual") is None else f"{d['actual']:.4g}"
        if name == "small_gain" and d.get("l1_l2") is not None:
            req, act = "1", f"{d['l1_l2']:.4g}"
        ratio = "-" if d.get("ratio") is None else f"{d['ratio']:.3g}"
        note = d.get("reason", "")
        if "orders_of_magnitude_short" in d:
            note = f"{d['orders_of_magnitude_short']:.1f} orders of magnitude short " + note
        lines.append(f"  {name:<11}{'yes' if d['holds'] else 'NO':<7}{req:>13}{act:>13}{ratio:>11}  {note}")
    lines.append("")
    lines.append("CERTIFIED: the gains satisfy DC1-DC4 and Theorem 1" if v.certified else
                 "NOT CERTIFIED: the sufficient conditions DC1-DC4 do not all hold for these gains")
    return "\n".join(lines)
