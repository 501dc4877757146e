"""``dptco certify``: check the paper's claims on a scenario (CONTRACT.md, certify).

Claims checked (each with the paper label, how it was checked, the printed value,
a corrected value where the printed one fails, and a witness state):

* ``U_equals_V`` (eq:U vs eq:V): symbolic, SymPy;
* ``U_lower``, ``U_upper`` (delta_low, delta_bar of eq:delta): exact eigenvalues of U's
  quadratic form on the reachable subspace sum_i e~_v^i = 0;
* ``W_lower``, ``W_upper`` (eps_low, eps_bar): exact given Property 3 (Lambda_s = diag(I, M, I));
* ``dot_U`` (eq:dot_U), ``dot_W`` (eq:dot_W) for the scenario's gains: random sampling and
  multi-start Ipopt over bounded reachable states;
* the same two inequalities along the simulated trajectory (slacks), and
* the empirical gain frontier: the smallest common factor on (c, k1, k2, sigma) that still
  converges at T, against the certified design of ``dptco design``.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .closed_loop import ClosedLoop
from .design import DesignSettings, design_gains
from .errors import ComputationError
from .jsonio import dumps, write_json_atomic, write_text_atomic
from .linear import late_phase
from .lyapunov import (LyapunovConstants, LyapunovFunctions, U_matrix, falsify, reachable_basis,
                       symbolic_lyapunov)
from .simulate import SimulationResult, SimulationSettings, simulate
from .system import Gains, NetworkedSystem
from .verify import Verification, problem_constants, verify_gains


def lyapunov_constants(v: Verification, gains: Gains, system: NetworkedSystem) -> LyapunovConstants:
    c = v.constants
    return LyapunovConstants(
        c_star=c["c_star"], c_Delta=c["c_Delta"], c_s=c["c_s"],
        k_tilde=float(v.conditions["small_gain"]["k_tilde"]), delta=c["delta"], delta_bar=c["delta_bar"],
        delta_low=c["delta_low"], eps_bar=c["eps_bar"], eps_low=c["eps_low"],
        sigma_max=float(gains.sigma.max()), theta_norm2=float(np.sum(system.theta**2)))


def _claim(name, label, holds, checked_by, printed, corrected, witness=None, **extra) -> dict:
    def num(x):
        return None if x is None or not math.isfinite(float(x)) else float(x)
    d = {"name": name, "label": label, "holds": bool(holds), "checked_by": checked_by,
         "printed": num(printed), "corrected": num(corrected), "witness": witness}
    d.update(extra)
    return d


# ------------------------------------------------------------- convergence
def converged(res: SimulationResult, tol: float = 1e-6) -> tuple[bool, str]:
    """Prescribed-time convergence with bounded internal signals: the run reaches T, the
    error at T is below ``tol`` and the scaled errors do not grow over the second half of the
    mu-clock (they stay within 10x of their maximum over the first half)."""
    if res.failure:
        return False, f"integration failed: {res.failure}"
    if res.error_at_T is None or not res.error_at_T <= tol:
        return False, f"error at T {res.error_at_T:.3g} > {tol:g}"
    s = res.scaled.get("s")
    if s is None:
        return True, "converged (physical run)"
    mag = np.linalg.norm(np.hstack([res.scaled["e_r_tilde"], res.scaled["e_s_tilde"]]), axis=1)
    half = s >= s[-1] / 2
    first, second = mag[~half].max(), mag[half].max()
    if second > 10 * first:
        return False, f"scaled errors grow (max {second:.3g} in the second half vs {first:.3g})"
    return True, "converged with bounded scaled errors"


GAIN_NAMES = ("c", "k1", "k2", "sigma")


def frontier(system: NetworkedSystem, direction: Gains | None = None, *, which: tuple[str, ...] = GAIN_NAMES,
             tol: float = 1e-6, iterations: int = 10, progress=None) -> dict:
    """Bisect (in log scale) for the smallest factor on the gains that still converges at T.

    ``direction`` defaults to the scenario's gains; ``which`` names the gains the factor multiplies
    (all of c, k1, k2, sigma by default, iota fixed), so a user can scale, say, only k2.
    """
    base = direction or system.gains
    unknown = set(which) - set(GAIN_NAMES)
    if unknown or not which:
        raise ValueError(f"frontier gains must be a non-empty subset of {GAIN_NAMES}, got {which}")
    settings = SimulationSettings.from_scenario(system.scenario, t_end=system.schedule.T + system.schedule.t0,
                                                segments=20, points_per_segment=5, rtol=1e-8, atol=1e-10,
                                                max_num_steps=50000)

    def ok(factor: float) -> tuple[bool, str]:
        try:
            res = simulate(system, settings, gains=base.scaled(factor, which))
        except ComputationError as exc:
            return False, exc.reason
        return converged(res, tol)

    trials = []
    good, why = ok(1.0)
    trials.append({"scale": 1.0, "converged": good, "why": why})
    if not good:
        return {"scale": None, "reason": f"the given gains do not converge ({why})", "trials": trials}
    lo = 1.0
    while True:
        lo /= 10.0
        g, w = ok(lo)
        trials.append({"scale": lo, "converged": g, "why": w})
        if not g:
            break
        if lo < 1e-8:
            return {"scale": lo, "reason": "converges for every factor tried (down to 1e-8)", "trials": trials}
    hi = lo * 10.0
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        g, w = ok(mid)
        trials.append({"scale": mid, "converged": g, "why": w})
        if g:
            hi = mid
        else:
            lo = mid
        if progress:
            progress()
    return {"scale": hi, "bracket": [lo, hi], "gains_scaled": list(which), "trials": trials}


# ------------------------------------------------------------- report
@dataclass
class CertifyReport:
    claims: list
    trajectory: dict
    frontier: dict
    certified: bool
    verification: Verification
    design: dict | None
    sim: SimulationResult | None = field(default=None, repr=False)
    slacks: dict | None = field(default=None, repr=False)
    late_phase: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"claims": self.claims, "trajectory": self.trajectory, "frontier": self.frontier,
                "certified": self.certified, "late_phase": self.late_phase}

    def summary_text(self) -> str:
        lines = [f"{'claim':<12}{'label':<16}{'holds':<7}{'checked by':<15}{'printed':>12}{'corrected':>12}"]
        for c in self.claims:
            pr = "-" if c["printed"] is None else f"{c['printed']:.4g}"
            co = "-" if c["corrected"] is None else f"{c['corrected']:.4g}"
            lines.append(f"{c['name']:<12}{c['label']:<16}{'yes' if c['holds'] else 'NO':<7}{c['checked_by']:<15}"
                         f"{pr:>12}{co:>12}")
        t = self.trajectory
        lines.append("")
        lines.append(f"along the trajectory: min slack of eq:dot_U {t['dot_U_min_slack']:.4g}, "
                     f"of eq:dot_W {t['dot_W_min_slack']:.4g}; converged: {t.get('converged')}")
        f = self.frontier
        if f.get("scale") is not None:
            lines.append(f"gain frontier: scale {f['scale']:.4g}; certified / frontier = 10^"
                         f"{f['certified_over_frontier_log10']:.2f}" if f.get("certified_over_frontier_log10")
                         is not None else f"gain frontier: scale {f['scale']:.4g}")
        lp = self.late_phase
        if lp.get("rate") is not None:
            lines.append(f"late-phase linearisation: growth rate {lp['rate']:.4g} "
                         f"(accuracy {lp['accuracy']:.2g}): {lp['verdict']}")
        lines.append(f"scenario gains certified by DC1-DC4: {self.certified}")
        return "\n".join(lines)


def certify(system: NetworkedSystem, *, samples: int = 3000, starts: int = 6, radius: float = 10.0,
            with_frontier: bool = True, frontier_gains: tuple[str, ...] = GAIN_NAMES,
            progress: bool = False) -> CertifyReport:
    """Run every check on a scenario's own gains (see the module docstring)."""
    pc = problem_constants(system)
    gains = system.gains
    v = verify_gains(pc, gains)
    lc = lyapunov_constants(v, gains, system)
    cl = ClosedLoop(system, gains)
    lf = LyapunovFunctions(cl, lc)
    N, n = system.N, system.n
    L = system.graph.laplacian
    claims = []

    # U = V (symbolic)
    if N * n <= 24:
        sym = symbolic_lyapunov(L, n, pc.delta)
        diff_zero = sym.U_minus_V == 0
        how = "symbolic"
        note = f"U - V = {sym.U_minus_V}" if N * n <= 4 else \
            "U - V = -(1/2) ||e~_varpi + e~_v||^2 (SymPy, exact)"
    else:
        diff = U_matrix(L, n, pc.delta) - U_matrix(L, n, pc.delta, 1.0)
        diff_zero = bool(np.allclose(diff, 0))
        how, note = "exact", "U - V has the quadratic form -(1/2) [I I]'[I I] (matrices compared)"
    wit = None
    if not diff_zero:
        e = np.zeros(2 * N * n)
        e[0], e[N * n] = 1.0, 1.0                 # e~_varpi^1 = e~_v^1 = e_1 ...
        e[N * n + n] = -1.0                       # ... and e~_v^2 = -e_1 keeps sum_i e~_v^i = 0
        e[n] = -1.0
        wit = {"e_r": e.tolist(), "U": float(e @ U_matrix(L, n, pc.delta) @ e),
               "V": float(e @ U_matrix(L, n, pc.delta, 1.0) @ e)}
    claims.append(_claim("U_equals_V", "eq:U", diff_zero, how, 0.5, 1.0, wit,
                         note=note + "; printed/corrected: the weight of Lambda_r2 in U for U = V"))

    # sandwich bounds of U on the reachable subspace
    B = reachable_basis(N, n)
    P = U_matrix(L, n, pc.delta)
    ev, vec = np.linalg.eigh(B.T @ P @ B)
    lo_ok = ev[0] >= pc.delta_low * (1 - 1e-12)
    hi_ok = ev[-1] <= pc.delta_bar * (1 + 1e-12)
    claims.append(_claim("U_lower", "eq:delta", lo_ok, "exact", pc.delta_low, ev[0],
                         None if lo_ok else {"e_r": (B @ vec[:, 0]).tolist()}))
    claims.append(_claim("U_upper", "eq:delta", hi_ok, "exact", pc.delta_bar, ev[-1],
                         None if hi_ok else {"e_r": (B @ vec[:, -1]).tolist()},
                         note="largest eigenvalue of U's quadratic form with sum_i e~_v^i = 0"))

    # sandwich bounds of W: eigenvalues of Lambda_s = {1} u eig(M(q)) over the box (Property 3)
    claims.append(_claim("W_lower", "eq:delta", pc.eps_low <= min(1.0, float(pc.k_m_low.min())) * (1 + 1e-12),
                         "exact", pc.eps_low, min(1.0, float(pc.k_m_low.min())),
                         note="Lambda_s = diag(I, M(q), I); k_mlow from Property 3"))
    claims.append(_claim("W_upper", "eq:delta", pc.eps_bar >= max(1.0, float(pc.k_m_bar.max())) * (1 - 1e-12),
                         "exact", pc.eps_bar, max(1.0, float(pc.k_m_bar.max()))))

    # Lemma 3 inequalities: falsifier
    fU = falsify(lf, "dot_U", samples=samples, starts=starts, radius=radius)
    fW = falsify(lf, "dot_W", samples=samples, starts=starts, radius=radius)
    fWh = falsify(lf, "dot_W", samples=samples, starts=starts, radius=radius, derivative="dW_half",
                  rhs="rhs_W_half")
    hyp = "DC1-DC4 hold for these gains" if v.certified else \
        "DC1-DC4 do not hold for these gains, so Lemma 3 does not promise the inequality"
    claims.append(_claim("dot_U", "eq:dot_U", fU.holds, "sampled+ipopt", fU.worst_violation, None, fU.witness,
                         relative_violation=fU.worst_relative, samples=fU.n_samples, starts=fU.n_starts,
                         note=f"max of dU/ds - (-c* U + c_Delta W) over tried states; {hyp}"))
    claims.append(_claim("dot_W", "eq:dot_W", fW.holds, "sampled+ipopt", fW.worst_violation,
                         fWh.worst_violation, fW.witness, relative_violation=fW.worst_relative,
                         corrected_holds=fWh.holds, samples=fW.n_samples, starts=fW.n_starts,
                         note="printed: W with ||theta~||^2; with varsigma = 2 mu^(2 iota-2) Omega' (...) the "
                              "cross terms 2 e~_s2' mu^(iota-1) Omega theta~ and -4 theta~' mu^(iota-1) Omega' e~_s2 "
                              "do not cancel. corrected: W with ||theta~||^2 / 2, where they cancel, and "
                              f"sigma_max ||theta||^2 / 2; {hyp}"))

    # along the trajectory
    sim, slacks, traj = None, None, {}
    try:
        sim = simulate(system, SimulationSettings.from_scenario(system.scenario))
    except ComputationError as exc:
        sim = exc.partial
        traj["failure"] = exc.reason
    if sim is not None and sim.scaled.get("X") is not None:
        Xs = sim.scaled["X"]
        slacks = lf.along(Xs)
        pre_t = sim.t[: len(Xs)]
        slacks["t"] = pre_t
        ok, why = converged(sim)
        traj.update({"dot_U_min_slack": float(slacks["slack_U"].min()),
                     "dot_W_min_slack": float(slacks["slack_W"].min()),
                     "dot_U_holds_along": bool(slacks["slack_U"].min() >= 0),
                     "dot_W_holds_along": bool(slacks["slack_W"].min() >= 0),
                     "dot_U_violated_fraction": float(np.mean(slacks["slack_U"] < 0)),
                     "dot_W_violated_fraction": float(np.mean(slacks["slack_W"] < 0)),
                     "converged": ok, "convergence": why, "error_at_T": sim.error_at_T})
    else:
        traj.update({"dot_U_min_slack": None, "dot_W_min_slack": None})

    # certified design and frontier
    design = None
    try:
        d = design_gains(pc, DesignSettings())
        design = d.to_dict()
        cert_gains = d.gains
    except ComputationError as exc:
        cert_gains = None
        design = {"error": exc.reason}
    front = {"scale": None, "certified_over_frontier_log10": None}
    if with_frontier:
        bar = None
        if progress:
            import sys

            from tqdm import tqdm

            bar = tqdm(total=10, desc="frontier bisection", unit="run", delay=2.0, file=sys.stderr, leave=False)
        fr = frontier(system, which=tuple(frontier_gains), progress=bar.update if bar else None)
        if bar:
            bar.close()
        front.update(fr)
        if fr.get("scale") is not None and cert_gains is not None:
            fg = gains.scaled(fr["scale"], tuple(frontier_gains))
            ratios = {"c": cert_gains.c / fg.c, "k1": float(np.max(cert_gains.k1 / fg.k1)),
                      "k2": float(np.max(cert_gains.k2 / fg.k2)),
                      "sigma": float(np.max(cert_gains.sigma / fg.sigma))}
            front["ratios_log10"] = {k: math.log10(r) for k, r in ratios.items()}
            front["certified_over_frontier_log10"] = max(front["ratios_log10"].values())
    return CertifyReport(claims, traj, front, bool(v.certified), v, design, sim, slacks,
                         _late_phase(system, gains))


LATE_PHASE_MAX_STATES = 3000  #: dense eigenvalues beyond this would dominate certify's run time


def _late_phase(system: NetworkedSystem, gains: Gains) -> dict:
    """The late-phase growth rate of the scaled errors and its verdict (linear.py)."""
    cl = ClosedLoop(system, gains)
    if cl.layout.n_scaled > LATE_PHASE_MAX_STATES:
        return {"rate": None, "verdict": None, "note": f"skipped: more than {LATE_PHASE_MAX_STATES} states"}
    lp = late_phase(cl)
    return {"rate": lp.rate, "accuracy": lp.accuracy, "verdict": lp.verdict}


def write_report(report: CertifyReport, system: NetworkedSystem, out: Path) -> Path:
    """Markdown report with its figures."""
    from . import plots

    out.mkdir(parents=True, exist_ok=True)
    figs = []
    if report.slacks is not None:
        fig = plots.slack_figure(report.slacks["t"], {"eq:dot_U slack": report.slacks["slack_U"],
                                                      "eq:dot_W slack": report.slacks["slack_W"]},
                                 "Slack of Lemma 3 along the trajectory (mu-clock form)")
        fig.savefig(out / "slack.png", dpi=130, bbox_inches="tight")
        figs.append("slack.png")
    if report.sim is not None:
        report.sim.plot(out)
        figs += ["gradient.png", "formation.png"]
    write_json_atomic(out / "certify.json", report.to_dict())
    sc = system.scenario
    lines = [f"# Certification report: {sc.name}", "",
             f"Scenario `{sc.path}`: N = {system.N}, model `{sc.model.kind}`, schedule `{sc.schedule.kind}`, "
             f"T = {sc.schedule.T}.", "",
             f"**Gains certified by DC1-DC4:** {'yes' if report.certified else 'no'}.", "",
             "## The paper's claims", "",
             "| claim | label | holds | checked by | printed | corrected |", "|---|---|---|---|---|---|"]
    for c in report.claims:
        fmt = lambda x: "-" if x is None else f"{x:.6g}"
        lines.append(f"| {c['name']} | {c['label']} | {'yes' if c['holds'] else '**no**'} | {c['checked_by']} | "
                     f"{fmt(c['printed'])} | {fmt(c['corrected'])} |")
    lines.append("")
    for c in report.claims:
        if c.get("note") or c.get("witness"):
            lines.append(f"- **{c['name']}**: {c.get('note', '')}")
            if c.get("witness"):
                w = json.dumps({k: (np.round(v, 6).tolist() if isinstance(v, list) else v)
                                for k, v in c["witness"].items()})
                lines.append(f"  witness: `{w[:600]}{'...' if len(w) > 600 else ''}`")
    lines += ["", "## Design criteria for the scenario's gains", ""]
    for name, d in report.verification.conditions.items():
        extra = d.get("reason") or (f"{d['orders_of_magnitude_short']:.1f} orders of magnitude short"
                                    if "orders_of_magnitude_short" in d else "")
        lines.append(f"- {name}: {'holds' if d['holds'] else '**fails**'} {extra}".rstrip())
    c = report.verification.constants
    k_t = report.verification.conditions["small_gain"].get("k_tilde")
    if c["c_star"] <= 0 or (k_t is not None and k_t <= 0):
        lines += ["", f"With these gains c* = {c['c_star']:.4g} and k~ = {k_t:.4g}: "
                  "the right-hand sides of (eq:dot_U) and (eq:dot_W) then contain growth terms "
                  "(-c* U >= 0, -k~ W >= 0), so where they hold they hold vacuously; Lemma 3 and "
                  "Theorem 1 make no promise for these gains."]
    t = report.trajectory
    lines += ["", "## Along the simulated trajectory", ""]
    if t.get("dot_U_min_slack") is not None:
        lines += [f"- minimum slack of (eq:dot_U): {t['dot_U_min_slack']:.4g} "
                  f"({100 * t['dot_U_violated_fraction']:.1f} % of the points violate it)",
                  f"- minimum slack of (eq:dot_W): {t['dot_W_min_slack']:.4g} "
                  f"({100 * t['dot_W_violated_fraction']:.1f} % of the points violate it)",
                  f"- the run {'converges' if t['converged'] else 'does not converge'}: {t['convergence']}; "
                  f"error at T {t['error_at_T']:.3g}"]
    lp = report.late_phase
    if lp.get("rate") is not None:
        lines += ["", "## Late phase, linearised", "",
                  f"The mu-clock loop linearised at its equilibrium for large ell (`dptco_sym.linear`) has "
                  f"largest real part **{lp['rate']:.4g}** (floating-point accuracy {lp['accuracy']:.2g}): "
                  + {"bounded": "the scaled errors stay bounded near T.",
                     "growing": f"the scaled errors grow like exp({lp['rate']:.3g} s) near T, so prescribed-time "
                                "convergence with bounded internal signals fails for these gains on this graph, "
                                "and the integration cost grows with them.",
                     "undecided": "the gains are too stiff for the eigenvalues to decide the sign."}[lp["verdict"]]]
    f = report.frontier
    lines += ["", "## Sufficient, not necessary", ""]
    if f.get("scale") is not None:
        lines.append(f"The smallest common factor on (c, k1, k2, sigma) that still converges at T is "
                     f"**{f['scale']:.4g}** (bisection by simulation).")
        if f.get("certified_over_frontier_log10") is not None:
            lines.append(f"The certified design (`dptco design`, margin 1 %) exceeds those frontier gains by up to "
                         f"**10^{f['certified_over_frontier_log10']:.2f}** "
                         f"({', '.join(f'{k}: 10^{v:.1f}' for k, v in f['ratios_log10'].items())}).")
    lines += ["", "DC1-DC4 are sufficient conditions built from worst-case Young and norm bounds "
              "(every cross term is bounded by its worst alignment, the Laplacian by lambda_2 and lambda_N, "
              "M(q) by k_mlow and k_mbar over the whole box). A simulation only needs the actual trajectory "
              "to stay bounded, so gains many orders of magnitude below the certificate still converge. "
              "When the inequalities of Lemma 3 fail along a converging run, that shows the Lyapunov "
              "argument is not tight (or, for eq:dot_W, not correct as printed), not that the controller fails.",
              ""]
    for fig in figs:
        lines.append(f"![{fig}]({fig})")
    path = out / "report.md"
    write_text_atomic(path, "\n".join(lines) + "\n")
    return path
