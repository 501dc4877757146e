"""Closed-loop simulation from t0, through the prescribed time T, to t_end.

Methods (``SimulationSettings.method``):

``scaled`` (default)
    CVODES (BDF, Newton, analytic Jacobian by AD) on the mu-clock formulation of
    :mod:`dptco_sym.closed_loop`; reaches ``T + t0 - closest`` (default 1e-9) at a
    cost that does not grow as ``closest -> 0``.
``physical``
    CVODES on the plain closed loop in t, stopped ``physical_stop`` before T. The
    states are differences of nearly equal numbers multiplied by growing powers of
    mu, so CVODES stalls as T approaches (CV_TOO_MUCH_WORK / error-test failures at a
    collapsing step) somewhere below ``T - 1e-4`` for the paper's case; see docs.
``rk4``
    The paper's fixed-step RK4 (h = 1e-5), compiled by CasADi (``mapaccum``); it
    becomes unstable shortly before T, where the closed loop's fast modes grow like mu.

After the pre-T phase the auxiliary states and theta_hat are frozen, tau = 0 and
the arms follow their free dynamics to t_end. No integrator
ever steps past T: each call ends at the end of its segment and CVODES stops
exactly there (checked in the tests).

A failed integration raises :class:`~dptco_sym.errors.ComputationError` whose
``partial`` is the :class:`SimulationResult` up to the failure.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .closed_loop import ClosedLoop
from .errors import ComputationError, as_interrupt
from .jsonio import dumps, savez_atomic, write_json_atomic  # noqa: F401
from .solvers import progress_bar
from .system import Gains, NetworkedSystem

METHODS = ("scaled", "physical", "rk4")
S_CAP = 1e12  #: largest mu-clock value integrated (s has no useful relative precision beyond)


@dataclass(frozen=True)
class SimulationSettings:
    """Integrator settings; every field has a default that reproduces the paper's case."""

    method: str = "scaled"          #: scaled | physical | rk4
    t_end: float = 5.0              #: end of the run (after T the arms move freely)
    rtol: float = 1e-10             #: CVODES relative tolerance
    atol: float = 1e-12             #: CVODES absolute tolerance
    closest: float = 1e-9           #: scaled: stop this far before T (remaining time)
    physical_stop: float = 1e-3     #: physical and rk4: stop this far before T
    rk4_step: float = 1e-5          #: rk4 step h
    segments: int = 40              #: integrator calls before T (progress, partial results)
    points_per_segment: int = 20    #: output points per segment
    post_points: int = 100          #: output points after T
    max_num_steps: int = 200000     #: CVODES steps allowed per segment
    krylov_max_step: float | None = 0.005  #: step cap in the integration variable with Krylov Newton solves
    linear_solver: str = "qr"       #: CasADi sparse linear solver for the Newton systems (qr scales
                                    #: linearly in N here; csparse quadratically, see docs/benchmarks.md)
    newton_scheme: str = "auto"     #: auto | direct (sparse factorisation) | block (GMRES with exact
                                    #: AD products, per-agent block-diagonal preconditioner; compiled)
                                    #: | block-direct (modified Newton with that matrix) | gmres |
                                    #: bcgstab | tfqmr (matrix-free, unpreconditioned). auto: direct
                                    #: below KRYLOV_FROM states, block-direct from there (direct factors fill
                                    #: on expander-like graphs, see docs/numerics.md)
    progress: bool = False          #: tqdm progress bar on stderr (shown after 2 s)
    jit: bool = False               #: compile the vector field to C (cached by expression hash)
    multistep: str = "auto"         #: scaled method, direct Newton: auto (Adams where the stiffness estimate
                                    #: allows, BDF elsewhere, chosen per segment) | bdf | adams
    atol_norm: bool = True          #: scaled method: atol acts as atol * max(1, max|X|) over each segment
                                    #: (X at its start), i.e. components far below the largest scaled
                                    #: error are controlled relative to it (docs/numerics.md)

    def __post_init__(self):
        from .validate import check_simulation_settings

        check_simulation_settings(self)   # SettingError (exit 2) naming the field and its flag

    @classmethod
    def from_scenario(cls, sc, **overrides) -> SimulationSettings:
        sim = sc.simulation
        kw = dict(t_end=sim.t_end, rtol=sim.rtol, atol=sim.atol, closest=sim.closest)
        kw.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**kw)


@dataclass
class SimulationResult:
    """A closed-loop trajectory with the names of the documented outputs; arrays are (K, N, n) or (K, N, p)."""

    method: str
    t: np.ndarray
    y: np.ndarray
    varpi: np.ndarray
    v: np.ndarray
    qdot: np.ndarray
    tau: np.ndarray
    theta_hat: np.ndarray
    ybar_error: np.ndarray          #: ybar - z*, computed without cancellation
    global_gradient: np.ndarray     #: ||sum_i grad f^i(ybar^i)|| (the paper's gradient figure)
    z_star: np.ndarray
    T: float
    t0: float
    t_end: float
    closest_to_T: float | None
    error_at_T: float | None
    pre_T: np.ndarray               #: mask of the points before the switch
    scaled: dict = field(default_factory=dict)   #: s, e_r_tilde, e_s_tilde (pre-T, scaled method)
    stats: dict = field(default_factory=dict)
    wall_s: float = 0.0
    failure: str | None = None
    settings: SimulationSettings | None = None

    def summary(self) -> dict:
        """The summary.json document (floats, None where undefined)."""
        def num(x):
            return None if x is None or not math.isfinite(float(x)) else float(x)
        err_end = None
        if len(self.t) and self.t[-1] >= self.t_end - 1e-12 and self.failure is None:
            err_end = float(np.max(np.linalg.norm(self.ybar_error[-1], axis=1)))
        doc = {
            "z_star": [float(x) for x in self.z_star], "T": self.T, "t0": self.t0, "t_end": self.t_end,
            "closest_to_T": num(self.closest_to_T), "error_at_T": num(self.error_at_T),
            "error_at_t_end": num(err_end),
            "tau_max": num(np.max(np.abs(self.tau))) if self.tau.size else None,
            "wall_s": self.wall_s, "method": self.method, "nsteps": int(self.stats.get("nsteps", 0)),
            "stats": {k: (float(v) if isinstance(v, (int, float, np.floating)) else v)
                      for k, v in self.stats.items()},
        }
        if self.scaled.get("e_r_tilde") is not None and len(self.scaled["e_r_tilde"]):
            doc["scaled_error_max"] = {"e_r_tilde": float(np.max(np.linalg.norm(self.scaled["e_r_tilde"], axis=1))),
                                       "e_s_tilde": float(np.max(np.linalg.norm(self.scaled["e_s_tilde"], axis=1)))}
        doc["incomplete"] = self.failure is not None   # partial result (failure or interruption)
        if self.failure:
            doc["failure"] = self.failure
        return doc

    def at(self, t: float) -> int:
        """Index of grid time t (exact match required)."""
        idx = np.nonzero(self.t == t)[0]
        if not idx.size:
            raise KeyError(f"t = {t} is not on the output grid (pass it in t_eval)")
        return int(idx[0])

    def plot(self, out_dir: str | Path | None = None):
        """The paper's two figures (gradient norm, formation); saved as PNG if out_dir is given."""
        from . import plots

        return plots.paper_figures(self, out_dir)


# --------------------------------------------------------------- helpers
def _readable(exc: Exception, where: str, method: str = "physical") -> str:
    text = str(exc)
    hints = {
        "CV_TOO_MUCH_WORK": "the integrator took max_num_steps steps without reaching the next output time: "
                            "increase max_num_steps, stop further from T, or use --method scaled",
        "CV_ERR_FAILURE": "the step size collapsed (repeated error-test failures): the closed loop is too stiff in "
                          "this formulation here; stop further from T or use --method scaled",
        "CV_CONV_FAILURE": "Newton iterations failed to converge at a collapsing step size: stop further from T or "
                           "use --method scaled",
        "CV_TOO_CLOSE": "the output interval is too short for the integrator",
        "CV_RHSFUNC_FAIL": "the vector field returned non-finite values",
    }
    for flag, hint in hints.items():
        if flag in text:
            if method == "scaled":  # already the robust formulation: point at what else to change
                hint = hint.replace(", or use --method scaled", "").replace(" or use --method scaled", "")
                hint = hint.replace("stop further from T", "check that the gains converge (dptco certify "
                                    "reports the frontier) or loosen rtol/atol")
            return f"{flag} {where}: {hint}"
    first = text.strip().splitlines()[-1] if text.strip() else type(exc).__name__
    return f"integrator failure {where}: {first}"


def _progress(total: int, enabled: bool, desc: str):
    return progress_bar(total, desc, "seg", enabled=enabled)


KRYLOV_FROM = 200  #: state count from which newton_scheme "auto" leaves plain sparse factorisation
NEWTON_SCHEMES = ("auto", "direct", "block", "block-direct", "gmres", "bcgstab", "tfqmr")


def newton_scheme_for(settings: SimulationSettings, n_states: int, blockable: bool) -> str:
    """The Newton linear-algebra scheme a run uses (``settings.newton_scheme`` with auto resolved).

    auto: ``direct`` below KRYLOV_FROM states; from there ``block-direct`` (modified Newton with the
    per-agent block-diagonal matrix, compiled) when the formulation has an agent structure and a C
    compiler is present, plain ``gmres`` otherwise (docs/numerics.md, "Linear algebra").
    """
    scheme = settings.newton_scheme
    if scheme not in NEWTON_SCHEMES:
        raise ValueError(f"newton_scheme must be one of {NEWTON_SCHEMES}, got {scheme!r}")
    if scheme == "auto":
        if n_states < KRYLOV_FROM:
            return "direct"
        from .jit import find_compiler

        return "block-direct" if blockable and find_compiler() else "gmres"
    if scheme.startswith("block") and not blockable:
        raise ValueError(f"newton_scheme {scheme!r} needs the scaled method's per-agent structure; "
                         "use direct or gmres with this method")
    return scheme


MULTISTEP = ("auto", "bdf", "adams")
ADAMS_MAX_H_RHO = 1.0   #: Adams while (average step of the last segment) * (spectral radius) stays below this


def _cvodes_options(settings: SimulationSettings, scheme: str, lmm: str = "bdf") -> dict:
    opts = {"abstol": settings.atol, "reltol": settings.rtol, "max_num_steps": settings.max_num_steps,
            "disable_internal_warnings": True, "linear_multistep_method": lmm}
    if scheme in ("direct", "block-direct"):   # block-direct: modified Newton with the block matrix
        opts.update(newton_scheme="direct", linear_solver=settings.linear_solver)
    elif scheme == "block":                    # exact AD products, block-diagonal preconditioner
        opts.update(newton_scheme="gmres", use_preconditioner=True, max_krylov=20,
                    linear_solver=settings.linear_solver)
    else:  # matrix-free Krylov: AD Jacobian-vector products, no factorisation
        opts.update(newton_scheme=scheme, use_preconditioner=False, max_krylov=50)
        if settings.krylov_max_step:
            # unpreconditioned GMRES needs h * |lambda| moderate; the scaled loop's fastest modes are
            # O(k2 / k_mlow), so the step is capped (cheap steps) rather than letting GMRES stall
            opts["max_step_size"] = settings.krylov_max_step
    return opts


def agent_block_jacobian(rhs_expr, x, owner: np.ndarray):
    """d rhs / d x restricted to the entries inside one agent, the diagonal, and the columns of the
    shared states (owner -1): block diagonal up to a few dense columns, so it factorises without
    fill whatever the graph. The entries dropped are the graph couplings (Laplacian terms) and
    the auxiliary mean's row."""
    J = ca.jacobian(rhs_expr, x)
    r, c = (np.asarray(a) for a in J.sparsity().get_triplet())
    keep = ((owner[r] == owner[c]) & (owner[r] >= 0)) | (r == c) | ((owner[c] < 0) & (owner[r] >= 0))
    n = x.numel()
    pattern = ca.Sparsity.triplet(n, n, r[keep].tolist(), c[keep].tolist()) + ca.Sparsity.diag(n)
    return ca.project(J, pattern)


def _cvodes(name: str, rhs_expr, x, p, settings: SimulationSettings, grid: np.ndarray, t=None,
            lmms: tuple[str, ...] = ("bdf",)):
    """CVODES (BDF or Adams, Newton, AD Jacobian) on a normalised segment [0, 1] with outputs at
    ``grid``; with ``settings.jit`` the vector field and its Jacobian are compiled C (cached by hash).
    One integrator per multistep method in ``lmms`` (a single one is returned bare)."""
    scheme = newton_scheme_for(settings, x.numel(), False)
    if settings.jit:
        from .jit import compiled, dae_function

        dae = compiled(dae_function(name + "_dae", x, p, rhs_expr, t))
    else:
        dae = {"x": x, "p": p, "ode": rhs_expr}
        if t is not None:
            dae["t"] = t
    Fs = tuple(ca.integrator(name, "cvodes", dae, 0.0, list(grid), _cvodes_options(settings, scheme, lmm))
               for lmm in lmms)
    return Fs[0] if len(Fs) == 1 else Fs


def spectral_radius_bound(J: np.ndarray, squarings: int = 4) -> float:
    """``||J^k||_F^(1/k)`` with ``k = 2^squarings``: an upper bound of the spectral radius that tends to
    it as k grows (Gelfand), computed with the matrix normalised so that powers cannot overflow."""
    nrm = float(np.linalg.norm(J))
    if not np.isfinite(nrm) or nrm == 0.0:
        return nrm
    A, log_scale = J / nrm, 0.0
    for _ in range(squarings):
        A = A @ A
        a = float(np.linalg.norm(A))
        if a == 0.0:
            return 0.0
        A, log_scale = A / a, 2.0 * log_scale + np.log(a)
    return float(nrm * np.exp(log_scale / 2 ** squarings))


class MultistepSwitch:
    """Per-segment choice between CVODES Adams (orders up to 12) and BDF (orders up to 5), as LSODA
    does: Adams while the last segment's average step h times the spectral radius rho of the Jacobian
    at the segment start stays below ``ADAMS_MAX_H_RHO`` (the early adaptation oscillation, where the
    step is set by accuracy), BDF where stability would bound Adams' step (the stiff late phase).
    Before any step is known the first segment assumes 1e4 steps. Both use Newton iterations."""

    def __init__(self, F_adams: ca.Function, F_bdf: ca.Function, jac: ca.Function):
        self.F = {"adams": F_adams, "bdf": F_bdf}
        self.jac = jac
        self.h_prev: float | None = None
        self.used: list[str] = []

    def __call__(self, a: float, b: float, x: np.ndarray) -> ca.Function:
        rho = spectral_radius_bound(np.array(self.jac(x)))
        h = self.h_prev if self.h_prev is not None else (b - a) * 1e-4
        lmm = "adams" if np.isfinite(rho) and h * rho < ADAMS_MAX_H_RHO else "bdf"
        self.used.append(lmm)
        return self.F[lmm]

    def done(self, a: float, b: float, nsteps: int) -> None:
        self.h_prev = (b - a) / max(1, nsteps)

    def fallback(self) -> ca.Function | None:
        """After a failed Adams segment, BDF for a retry of the same segment (None if it was BDF):
        a step-count or convergence failure of Adams is the stiffness the estimate missed."""
        if not self.used or self.used[-1] != "adams":
            return None
        self.used[-1] = "bdf"
        return self.F["bdf"]


def _cvodes_block(cl: ClosedLoop, settings: SimulationSettings, grid: np.ndarray, scheme: str) -> ca.Function:
    """CVODES on the scaled segment ``dS F(rho Y) / rho`` with the block Newton schemes.

    The vector field is the mapped per-agent formulation (:meth:`ClosedLoop.scaled_mapped`) and the
    Newton matrix its per-agent block diagonal (:meth:`ClosedLoop.scaled_block_jacobian`), compiled
    together with the exact forward derivative (:func:`jit.compiled_with_jacobian`): the generated C
    and its compile time do not grow with N."""
    from .jit import compiled_with_jacobian

    nx = cl.layout.n_scaled
    Y, par = ca.MX.sym("x", nx), ca.MX.sym("p", 2)
    f = ca.Function("scaled_map_rhs", [Y, par], [par[0] * cl.scaled_mapped(par[1] * Y) / par[1]],
                    ["x", "p"], ["ode"])
    pattern = cl.scaled_block_pattern()
    Jf = ca.Function("scaled_map_block", [Y, par], [par[0] * cl.scaled_block_jacobian(par[1] * Y, pattern)])
    ext = compiled_with_jacobian(f, Jf)
    xm, pm = ca.MX.sym("x", nx), ca.MX.sym("p", 2)
    F = ca.integrator("scaled_cvodes", "cvodes", {"x": xm, "p": pm, "ode": ext(xm, pm)}, 0.0, list(grid),
                      _cvodes_options(settings, scheme))
    assembled = F.get_function("jacF").sparsity_out(0)
    if assembled != pattern[0]:
        raise ComputationError(f"{scheme} Newton: CasADi {ca.__version__} assembled a Jacobian with "
                               f"{assembled.nnz()} entries instead of the block pattern's "
                               f"{pattern[0].nnz()}; use newton_scheme direct or gmres")
    return F


def scaled_integrator(cl: ClosedLoop, settings: SimulationSettings, grid: np.ndarray) -> ca.Function:
    """The normalised-segment integrator of the scaled method, parameters ``(dS, rho)``: the SX
    formulation with a direct or matrix-free Newton scheme, the mapped one with the block schemes."""
    scheme = newton_scheme_for(settings, cl.layout.n_scaled, True)
    if settings.multistep not in MULTISTEP:
        raise ValueError(f"multistep must be one of {MULTISTEP}, got {settings.multistep!r}")
    if scheme.startswith("block"):
        return _cvodes_block(cl, settings, grid, scheme)
    Xs, dS, rhs = scaled_segment_rhs(cl)
    # auto: the Adams/BDF switch where the mu-clock is logarithmic in mu (mu_dot / mu^2 -> g_limit > 0:
    # reciprocal, power m = 1); with g_limit = 0 (exp, power m > 1) segments grow without bound in s and
    # a run through the switch was measured to exhaust max_num_steps where BDF alone does not
    if settings.multistep == "auto" and scheme == "direct" and cl.system.schedule.g_limit > 0:
        F_adams, F_bdf = _cvodes("scaled_cvodes", rhs, Xs, dS, settings, grid, lmms=("adams", "bdf"))
        X = ca.SX.sym("X", cl.layout.n_scaled)
        return MultistepSwitch(F_adams, F_bdf, ca.Function("J", [X], [ca.jacobian(cl.scaled(X), X)]))
    lmm = "adams" if settings.multistep == "adams" else "bdf"
    return _cvodes("scaled_cvodes", rhs, Xs, dS, settings, grid, lmms=(lmm,))


def _accumulate(stats: dict, new: dict) -> None:
    for key in ("nsteps", "nfevals", "n_call_jacF", "netfails", "nncfails", "nniters", "nlinsetups"):
        stats[key] = stats.get(key, 0) + int(new.get(key, 0))
    stats["njevals"] = stats.get("n_call_jacF", 0)
    stats["hlast"] = float(new.get("hlast", float("nan")))


def _segments(start: float, stop: float, breakpoints, n_segments: int, geometric_in=None) -> np.ndarray:
    """Segment boundaries from start to stop including every breakpoint."""
    if geometric_in is not None:  # geometric in the remaining time, plus uniform in t
        T_end = geometric_in
        base = np.concatenate([T_end - np.geomspace(T_end - start, T_end - stop, n_segments + 1),
                               np.linspace(start, T_end, n_segments + 1)[:-1]])
    else:
        base = np.linspace(start, stop, n_segments + 1)
    keep = set(float(b) for b in breakpoints if start < b < stop)   # user times are kept exactly
    cand = np.unique(np.concatenate([[start, stop], [b for b in base if start < b < stop], sorted(keep)]))
    out = [cand[0]]
    for b in cand[1:]:
        if b - out[-1] > 1e-6 * max(abs(b), 1e-4):  # relative to the point itself
            out.append(b)
        elif b in keep or b == cand[-1]:
            out[-1] = b   # replace a near-duplicate by the point that must be on the grid
    return np.array(out)


def _stop_on_interrupt(exc: BaseException, out_abscissae: list, out_x: list, stats: dict, where: str) -> str:
    """SIGINT/SIGTERM inside an integration loop: keep the whole points done (an output of the
    interrupted step is dropped), record the signal, return the failure text; re-raise anything else."""
    intr = as_interrupt(exc)
    if intr is None:
        raise exc
    k = min(len(out_abscissae), len(out_x))
    del out_abscissae[k:], out_x[k:]
    stats["interrupted"] = intr.signum
    return f"interrupted by {intr.signal_name} {where}"


def _segment_loop(F: ca.Function, x0: np.ndarray, bounds: np.ndarray, K: int, params, where, method: str,
                  settings: SimulationSettings, desc: str, scale=None):
    """Call the normalised-segment integrator ``F`` once per segment [a, b] of ``bounds``.

    ``params(a, b)`` gives F's parameter vector and ``where(a, b, x)`` the text locating a failure.
    With ``scale(x)``, F integrates ``x / rho`` with ``rho = scale(x)`` at the segment start passed
    as its last parameter (so its absolute tolerance acts as ``atol * rho`` on x).
    Returns the output abscissae (K per segment, the segment end exact), the states, the
    accumulated statistics and the failure reason (None if every segment succeeded).
    """
    out_s, out_x, stats, failure = [bounds[0]], [x0], {}, None
    bar = _progress(len(bounds) - 1, settings.progress, desc)
    x = x0
    frac = np.linspace(0, 1, K + 1)[1:]
    a = b = bounds[0]
    switch = F if isinstance(F, MultistepSwitch) else None
    try:   # SIGINT/SIGTERM: stop, keep the segments done (stats["interrupted"] = signal number)
        for a, b in zip(bounds[:-1], bounds[1:]):
            rho = 1.0 if scale is None else float(scale(x))
            p = np.atleast_1d(params(a, b)) if scale is None else np.r_[params(a, b), rho]
            if switch is not None:
                F = switch(a, b, x)
            try:
                res = rho * np.asarray(F(x0=x / rho, p=p)["xf"])
            except RuntimeError as exc:
                if as_interrupt(exc) is not None:
                    raise as_interrupt(exc) from None
                retry = switch.fallback() if switch is not None else None
                if retry is None:
                    failure = _readable(exc, where(a, b, x), method)
                    break
                F = retry
                stats["adams_retried_with_bdf"] = stats.get("adams_retried_with_bdf", 0) + 1
                try:
                    res = rho * np.asarray(F(x0=x / rho, p=p)["xf"])
                except RuntimeError as exc2:
                    if as_interrupt(exc2) is not None:
                        raise as_interrupt(exc2) from None
                    failure = _readable(exc2, where(a, b, x), method)
                    break
            _accumulate(stats, F.stats())
            if switch is not None:
                switch.done(a, b, int(F.stats().get("nsteps", 0)))
                stats["adams_segments"] = switch.used.count("adams")
            if not np.all(np.isfinite(res)):
                failure = f"non-finite values {where(a, b, x)}"
                break
            pts = a + (b - a) * frac
            pts[-1] = b
            out_s.extend(pts)
            out_x.extend(res.T)
            x = res[:, -1]
            if bar:
                bar.update()
    except (KeyboardInterrupt, SystemError) as exc:
        failure = _stop_on_interrupt(exc, out_s, out_x, stats, where(a, b, x))
    if bar:
        bar.close()
    return np.array(out_s), np.array(out_x), stats, failure


# --------------------------------------------------------------- pre-T phases
def _norm_scale(x: np.ndarray) -> float:
    return max(1.0, float(np.abs(x).max()))


def _unit_scale(x: np.ndarray) -> float:
    return 1.0


def scaled_segment_rhs(cl: ClosedLoop):
    """The mu-clock vector field of ``Y = X / rho`` on a normalised segment, parameters ``(dS, rho)``:
    ``dS * F(rho Y) / rho`` (rho = 1 unless ``settings.atol_norm``)."""
    Xs = ca.SX.sym("X", cl.layout.n_scaled)
    par = ca.SX.sym("dS_rho", 2)
    return Xs, par, par[0] * cl.scaled(par[1] * Xs) / par[1]


def _run_scaled(cl: ClosedLoop, settings: SimulationSettings, t_eval_pre) -> dict:
    sch, g = cl.system.schedule, cl.gains
    T_end = sch.T + sch.t0
    X0 = cl.scaled_from_physical(sch.t0, cl.initial_physical())
    # aim 0.1 % past the requested distance: ell is integrated, so the reached remaining time
    # tau(ell) carries the integrator's relative error and must not land just short of it
    tau_stop = 0.999 * settings.closest
    capped = False
    if not float(sch.s_of_remaining(tau_stop)) <= S_CAP:
        # the mu-clock needed exceeds S_CAP (exp schedule: s grows like exp(1/tau)); find the
        # remaining time where s = S_CAP by bisection on the monotone s(tau)
        lo, hi = tau_stop, sch.T
        for _ in range(200):
            mid = math.sqrt(lo * hi)
            if float(sch.s_of_remaining(mid)) > S_CAP:
                lo = mid
            else:
                hi = mid
        tau_stop, capped = hi, True
    s_stop = float(sch.s_of_remaining(tau_stop))
    s_user = [float(sch.s_of_t(t)) for t in t_eval_pre]
    # boundaries geometric in the remaining time (uniform in s for reciprocal mu) and uniform in t,
    # mapped to s from the remaining time itself (no T - t cancellation)
    tau_b = np.concatenate([np.geomspace(sch.T, tau_stop, settings.segments + 1),
                            sch.T - np.linspace(0.0, sch.T, settings.segments + 1)[1:-1]])
    tau_b = tau_b[(tau_b > tau_stop) & (tau_b < sch.T)]
    bounds = _segments(0.0, s_stop, s_user + [float(x) for x in sch.s_of_remaining(tau_b)], settings.segments)
    K = settings.points_per_segment
    F = scaled_integrator(cl, settings, np.linspace(0, 1, K + 1)[1:])
    ell_slice = cl.layout.scaled_slices()["ell"]
    def where(a, b, x):
        return (f"in the mu-clock segment s in [{a:.6g}, {b:.6g}] "
                                 f"(T - t = {float(sch.tau_from_ell(x[ell_slice][0])):.3g})")
    s_arr, Xarr, stats, failure = _segment_loop(F, X0, bounds, K, lambda a, b: b - a, where, "scaled",
                                                settings, "scaled",
                                                scale=_norm_scale if settings.atol_norm else _unit_scale)
    conv = cl.physical_from_scaled.map(len(Xarr))
    rem, varpi, v, y, qdot, tau, th = (np.asarray(a).T for a in conv(Xarr.T))
    rem = rem.ravel()
    t = T_end - rem
    t[0] = sch.t0
    for tu, su in zip(t_eval_pre, s_user):   # user times exactly on the grid
        hit = np.nonzero(np.isclose(s_arr, su, rtol=0, atol=1e-12 * max(1.0, su)))[0]
        if hit.size:
            t[hit[0]] = tu
    sl = cl.layout.scaled_slices()
    N, n = cl.layout.N, cl.layout.n
    inv = np.exp(-g.iota * Xarr[:, sl["ell"]])
    ybar_err = (inv * (Xarr[:, sl["e_varpi"]] + Xarr[:, sl["e_s1"]])).reshape(-1, N, n)
    e_r = Xarr[:, sl["e_varpi"].start:sl["e_v"].stop]
    e_s = Xarr[:, sl["e_s1"].start:sl["e_s2"].stop]
    if capped and failure is None:
        stats["note"] = (f"mu-clock capped at s = {S_CAP:g} (T - t = {tau_stop:.3g}): this schedule's mu-clock "
                         f"grows too fast to reach T - {settings.closest:g} in floating point")
    return dict(t=t, remaining=rem, varpi=varpi, v=v, y=y, qdot=qdot, tau=tau, theta_hat=th,
                ybar_error=ybar_err, scaled={"s": s_arr, "e_r_tilde": e_r, "e_s_tilde": e_s,
                                             "ell": Xarr[:, sl["ell"]].ravel(), "X": Xarr},
                stats=stats, failure=failure)


def _physical_arrays(cl: ClosedLoop, t: np.ndarray, xs: np.ndarray) -> dict:
    L = cl.layout
    N, n = L.N, L.n
    sl = L.physical_slices()
    taus = np.asarray(cl.physical_tau.map(len(t))(t[None, :], xs.T)).T if len(t) else np.zeros((0, N * n))
    q = xs[:, sl["q"]].reshape(-1, N, n)
    return dict(varpi=xs[:, sl["varpi"]], v=xs[:, sl["v"]], y=xs[:, sl["q"]], qdot=xs[:, sl["qdot"]],
                tau=taus, theta_hat=xs[:, sl["theta_hat"]],
                ybar_error=q - cl.offsets[None] - cl.z_star[None, None, :])


def _physical_segments(cl: ClosedLoop, settings: SimulationSettings, t_eval_pre):
    """(T + t0, segment boundaries in t up to T + t0 - physical_stop) for the physical-time methods."""
    sch = cl.system.schedule
    T_end = sch.T + sch.t0
    return T_end, _segments(sch.t0, T_end - settings.physical_stop, t_eval_pre, settings.segments,
                            geometric_in=T_end)


def _run_physical(cl: ClosedLoop, settings: SimulationSettings, t_eval_pre) -> dict:
    T_end, bounds = _physical_segments(cl, settings, t_eval_pre)
    K = settings.points_per_segment
    xs_sym = ca.SX.sym("x", cl.layout.n_physical)
    par = ca.SX.sym("par", 2)  # segment start, length
    sig = ca.SX.sym("sigma")
    rhs = par[1] * cl.physical(par[0] + sig * par[1], xs_sym)
    F = _cvodes("physical_cvodes", rhs, xs_sym, par, settings, np.linspace(0, 1, K + 1)[1:], t=sig)
    def where(a, b, x):
        return f"in physical time t in [{a:.9g}, {b:.9g}] (T - t = {T_end - a:.3g})"
    t, xs, stats, failure = _segment_loop(F, cl.initial_physical(), bounds, K, lambda a, b: [a, b - a], where,
                                          "physical", settings, "physical")
    arrs = _physical_arrays(cl, t, xs)
    return dict(t=t, remaining=T_end - t, stats=stats, failure=failure, scaled={}, **arrs)


def _rk4_functions(cl: ClosedLoop, chunk: int):
    x = ca.SX.sym("x", cl.layout.n_physical)
    t = ca.SX.sym("t")
    h = ca.SX.sym("h")
    f = cl.physical
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    xt = ca.vertcat(x, t)
    step = ca.Function("rk4_step", [xt, h], [ca.vertcat(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h)],
                       ["xt", "h"], ["xt_next"])
    many = step.mapaccum("rk4_chunk", chunk)
    return step, many


def _run_rk4(cl: ClosedLoop, settings: SimulationSettings, t_eval_pre) -> dict:
    sch = cl.system.schedule
    T_end, bounds = _physical_segments(cl, settings, t_eval_pre)
    K = settings.points_per_segment
    chunk = 1000
    step, many = _rk4_functions(cl, chunk)
    if settings.jit:
        from .jit import compiled

        step, many = compiled(step, with_jacobian=False), compiled(many, with_jacobian=False)
    x = cl.initial_physical()
    scale = max(1.0, float(np.max(np.abs(x))))
    out_t, out_x, failure, nsteps = [sch.t0], [x], None, 0
    grid = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        pts = a + (b - a) * np.linspace(0, 1, K + 1)[1:]
        pts[-1] = b
        grid.extend(pts)
    bar = _progress(len(grid), settings.progress, "rk4")
    t_cur = sch.t0
    stats = {}
    try:   # SIGINT/SIGTERM: stop, keep the grid points done
        for t_next in grid:
            n_steps = max(1, int(math.ceil((t_next - t_cur) / settings.rk4_step - 1e-9)))
            h = (t_next - t_cur) / n_steps
            xt = np.concatenate([x, [t_cur]])
            done = 0
            while done < n_steps and failure is None:
                if n_steps - done >= chunk:
                    xt = np.asarray(many(xt, h))[:, -1]
                    done += chunk
                else:
                    xt = np.asarray(step(xt, h)).ravel()
                    done += 1
                if not np.all(np.isfinite(xt)) or np.max(np.abs(xt[:-1])) > 1e8 * scale:
                    failure = (f"RK4 with h = {settings.rk4_step:g} became unstable near t = {xt[-1]:.6g} "
                               f"(T - t = {T_end - xt[-1]:.3g}): the closed loop's fast modes grow like mu; "
                               "use --method scaled")
            nsteps += done
            if failure:
                break
            x = xt[:-1]
            t_cur = t_next
            out_t.append(t_next)
            out_x.append(x)
            if bar:
                bar.update()
    except (KeyboardInterrupt, SystemError) as exc:
        failure = _stop_on_interrupt(exc, out_t, out_x, stats,
                                     f"near t = {t_cur:.6g} (T - t = {T_end - t_cur:.3g})")
    if bar:
        bar.close()
    t = np.array(out_t)
    arrs = _physical_arrays(cl, t, np.array(out_x))
    return dict(t=t, remaining=T_end - t, stats={"nsteps": nsteps, "nfevals": 4 * nsteps, "njevals": 0, **stats},
                failure=failure, scaled={}, **arrs)


# --------------------------------------------------------------- after T
def _run_free(cl: ClosedLoop, settings: SimulationSettings, t_last: float, y_last, qd_last,
              t_eval_post) -> tuple[np.ndarray, np.ndarray, dict, str | None]:
    sch = cl.system.schedule
    T_end = sch.T + sch.t0
    grid = np.unique(np.concatenate([np.linspace(T_end, settings.t_end, settings.post_points),
                                     [t for t in t_eval_post if T_end <= t <= settings.t_end]]))
    grid = grid[grid > t_last]
    if not grid.size:
        return np.zeros(0), np.zeros((0, 2 * cl.layout.N * cl.layout.n)), {}, None
    x = ca.SX.sym("x", 2 * cl.layout.N * cl.layout.n)
    opts = {"abstol": settings.atol, "reltol": settings.rtol, "max_num_steps": settings.max_num_steps,
            "disable_internal_warnings": True}
    F = ca.integrator("free_cvodes", "cvodes", {"x": x, "ode": cl.free(x)}, t_last, list(grid), opts)
    try:
        res = np.asarray(F(x0=np.concatenate([y_last, qd_last]))["xf"]).T
    except (RuntimeError, KeyboardInterrupt) as exc:
        intr = as_interrupt(exc)
        if intr is not None:
            return (np.zeros(0), np.zeros((0, x.numel())), {"interrupted": intr.signum},
                    f"interrupted by {intr.signal_name} in the free motion after T")
        return np.zeros(0), np.zeros((0, x.numel())), {}, _readable(exc, "in the free motion after T")
    st = {}
    _accumulate(st, F.stats())
    return grid, res, st, None


# --------------------------------------------------------------- entry point
def simulate(system: NetworkedSystem, settings: SimulationSettings = SimulationSettings(),
             t_eval=None, gains: Gains | None = None) -> SimulationResult:
    """Run the closed loop; raises ComputationError (with ``partial``) on integrator failure."""
    if settings.method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {settings.method!r}")
    t_start = time.perf_counter()
    cl = ClosedLoop(system, gains)
    sch = system.schedule
    T_end = sch.T + sch.t0
    from .validate import check_run

    # t_end, the stop distance and every t_eval time against T (SettingError naming the flag)
    t_eval = check_run(settings, sch.T, sch.t0, t_eval)
    stop = settings.closest if settings.method == "scaled" else settings.physical_stop
    pre_eval = [t for t in t_eval if t < T_end - stop]
    runner = {"scaled": _run_scaled, "physical": _run_physical, "rk4": _run_rk4}[settings.method]
    pre = runner(cl, settings, pre_eval)
    N, n, p = cl.layout.N, cl.layout.n, cl.layout.p
    K = len(pre["t"])
    def shape(a, w):
        return np.asarray(a).reshape(K, N, w)
    t_last = float(pre["t"][-1])
    closest = float(pre["remaining"][-1])
    err_T = float(np.max(np.linalg.norm(pre["ybar_error"][-1], axis=1)))
    parts = {k: shape(pre[k], n) for k in ("y", "varpi", "v", "qdot", "tau")}
    parts["theta_hat"] = shape(pre["theta_hat"], p)
    parts["ybar_error"] = np.asarray(pre["ybar_error"]).reshape(K, N, n)
    stats = dict(pre["stats"])
    failure = pre["failure"]
    mask = np.ones(K, bool)
    if failure is None:
        tg, xs, st, failure = _run_free(cl, settings, t_last, parts["y"][-1].ravel(), parts["qdot"][-1].ravel(),
                                        t_eval)
        if "interrupted" in st:
            stats["interrupted"] = st["interrupted"]
        if tg.size:
            M = len(tg)
            y_post = xs[:, : N * n].reshape(M, N, n)
            parts["y"] = np.concatenate([parts["y"], y_post])
            parts["qdot"] = np.concatenate([parts["qdot"], xs[:, N * n:].reshape(M, N, n)])
            for k in ("varpi", "v", "theta_hat"):
                parts[k] = np.concatenate([parts[k], np.repeat(parts[k][-1:], M, axis=0)])
            parts["tau"] = np.concatenate([parts["tau"], np.zeros((M, N, n))])
            # after T: ybar - z* = (y - omega - varpi_frozen) + (varpi_frozen - z*); the first term from the
            # free motion, the second from the last pre-T value (no cancellation against z*)
            drift = y_post - parts["y"][K - 1][None]
            parts["ybar_error"] = np.concatenate([parts["ybar_error"], parts["ybar_error"][K - 1][None] + drift])
            mask = np.concatenate([mask, np.zeros(M, bool)])
            pre_t = pre["t"]
            pre["t"] = np.concatenate([pre_t, tg])
            stats["post_T_nsteps"] = st.get("nsteps", 0)
            stats["nsteps"] = stats.get("nsteps", 0) + st.get("nsteps", 0)
    global_grad = np.linalg.norm(system.objective.sum_gradient_difference(cl.z_star, parts["ybar_error"]), axis=1)
    result = SimulationResult(
        method=settings.method, t=np.asarray(pre["t"]), **parts, global_gradient=global_grad, z_star=cl.z_star,
        T=sch.T, t0=sch.t0,
        t_end=settings.t_end, closest_to_T=closest, error_at_T=err_T, pre_T=mask, scaled=pre["scaled"],
        stats=stats, wall_s=time.perf_counter() - t_start, failure=failure, settings=settings)
    missing = [t for t in t_eval if not np.any(result.t == t)] if failure is None else []
    if missing:   # every requested time is on the grid or refused up front: never silently dropped
        raise ComputationError(f"requested output times {missing[:5]} did not land on the grid", partial=result)
    if "interrupted" in stats:
        from .errors import Interrupted

        raise Interrupted(stats["interrupted"], partial=result)
    if failure:
        raise ComputationError(failure, partial=result)
    return result


def write_outputs(result: SimulationResult, out: Path) -> None:
    """trajectory.npz, summary.json and the paper's figures (docs/cli.md)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    extra = {}
    if result.scaled.get("s") is not None:
        extra = {"s": result.scaled["s"], "e_r_tilde": result.scaled["e_r_tilde"],
                 "e_s_tilde": result.scaled["e_s_tilde"]}
    savez_atomic(out / "trajectory.npz", t=result.t, y=result.y, varpi=result.varpi, v=result.v,
                        qdot=result.qdot, tau=result.tau, theta_hat=result.theta_hat,
                        ybar_error=result.ybar_error, global_gradient=result.global_gradient,
                        z_star=result.z_star, pre_T=result.pre_T, **extra)
    write_json_atomic(out / "summary.json", result.summary())
    if len(result.t) > 1 and "interrupted" not in result.stats:   # interrupted: data first, fast
        result.plot(out)
