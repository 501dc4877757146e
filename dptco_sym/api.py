"""The Python interface: load a scenario, then simulate, verify, design, certify or export it.

Every function takes a scenario as a path, a parsed :class:`~dptco_sym.scenario.Scenario`
or a built :class:`~dptco_sym.system.NetworkedSystem`. Bad input raises
:class:`~dptco_sym.errors.ScenarioError` (a ``ValueError``) naming the file and the key.
:func:`simulate` does not raise on a failed integration: like SciPy's ``solve_ivp`` it returns
a :class:`SimulationResult` with ``success = False``, a :class:`Status` and a readable
``message``, and keeps the trajectory computed up to the failure.
"""
from __future__ import annotations

import enum
import functools
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ComputationError, ModelError, ScenarioError
from .scenario import Scenario, load_scenario

__all__ = [
    "SimulationResult",
    "Status",
    "certify",
    "design",
    "load",
    "load_result",
    "regressor",
    "simulate",
    "verify",
]

#: trajectory arrays of ``trajectory.npz`` (and of :class:`SimulationResult`)
TRAJECTORY_KEYS = ("t", "y", "varpi", "v", "qdot", "tau", "theta_hat", "ybar_error",
                   "global_gradient", "z_star", "pre_T")


class Status(enum.Enum):
    """Outcome of a simulation (one value per way a run can end, as diffrax's ``RESULTS``)."""

    successful = "successful"                  #: reached t_end
    max_steps_reached = "max_steps_reached"    #: CVODES hit ``max_num_steps`` in a segment
    integrator_failure = "integrator_failure"  #: step-size collapse, Newton failure, solver error
    nonfinite = "nonfinite"                    #: the state or the vector field became NaN/inf
    unstable = "unstable"                      #: the fixed-step RK4 run blew up near T
    interrupted = "interrupted"                #: stopped by the user (SIGINT/SIGTERM)

    @classmethod
    def from_failure(cls, failure: str | None) -> Status:
        """The status matching a failure reason of the simulator (``None``: successful).

        Examples
        --------
        >>> Status.from_failure("CV_TOO_MUCH_WORK in physical time t in [1.9, 1.99]: ...")
        <Status.max_steps_reached: 'max_steps_reached'>
        >>> Status.from_failure(None).name
        'successful'
        """
        if not failure:
            return cls.successful
        text = failure.lower()
        if "interrupt" in text or "sigterm" in text or "sigint" in text:
            return cls.interrupted
        if "cv_too_much_work" in text or "max_num_steps" in text or "max_steps" in text:
            return cls.max_steps_reached
        if "non-finite" in text or "nonfinite" in text or "cv_rhsfunc_fail" in text:
            return cls.nonfinite
        if "unstable" in text:
            return cls.unstable
        return cls.integrator_failure


def _frozen(a) -> np.ndarray:
    a = np.array(a)          # a copy, so freezing never touches the caller's array
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A closed-loop run (as SciPy's ``OdeResult``: ``success``, ``status``, ``message``, arrays).

    Arrays are read-only: ``t`` (K,), ``y``, ``varpi``, ``v``, ``qdot``, ``tau``, ``ybar_error``
    (K, N, n), ``theta_hat`` (K, N, p), ``global_gradient`` (K,) = ||sum_i grad f^i(ybar^i)||,
    ``z_star`` (n,), ``pre_T`` (K,) True before the switch at T + t0. ``varpi`` is in the
    optimisation coordinates ybar = y - omega (eq:dot_varpi), ``y`` the physical output.
    ``summary`` is the ``summary.json`` document. Agents are numbered 0..N-1 as in the scenario.
    """

    success: bool
    status: Status
    message: str
    t: np.ndarray
    y: np.ndarray
    varpi: np.ndarray
    v: np.ndarray
    qdot: np.ndarray
    tau: np.ndarray
    theta_hat: np.ndarray
    ybar_error: np.ndarray
    global_gradient: np.ndarray
    z_star: np.ndarray
    pre_T: np.ndarray
    summary: dict = field(repr=False)
    extra: dict = field(default_factory=dict, repr=False)   #: scaled-method arrays (s, e_r_tilde, e_s_tilde)

    # ---- scalar views of the summary
    @property
    def T(self) -> float:
        """Prescribed convergence time T of the schedule (Definition 1)."""
        return float(self.summary["T"])

    @property
    def t0(self) -> float:
        """Initial time t0."""
        return float(self.summary["t0"])

    @property
    def t_end(self) -> float:
        """End of the requested horizon."""
        return float(self.summary["t_end"])

    @property
    def method(self) -> str:
        """Integration method (scaled, physical or rk4)."""
        return str(self.summary["method"])

    @property
    def error_at_T(self) -> float | None:
        """max_i ||ybar^i - z*|| at the last point integrated before T + t0."""
        return self.summary.get("error_at_T")

    @property
    def closest_to_T(self) -> float | None:
        """T + t0 minus the last time integrated before the switch."""
        return self.summary.get("closest_to_T")

    def __repr__(self) -> str:
        K, N, n = self.y.shape
        return (f"SimulationResult(success={self.success}, status={self.status.name}, method={self.method!r}, "
                f"K={K}, N={N}, n={n}, t=[{self.t[0]:g}, {self.t[-1]:g}], message={self.message!r})")

    # ---- conversions
    @classmethod
    def from_simulation(cls, res, failure: str | None = None) -> SimulationResult:
        """Wrap a :class:`dptco_sym.simulate.SimulationResult` (complete or partial)."""
        failure = failure or res.failure
        status = Status.from_failure(failure)
        summary = res.summary()
        summary["status"] = status.value
        summary["message"] = _message(status, failure, summary)
        extra = {}
        if res.scaled.get("s") is not None:
            extra = {k: _frozen(res.scaled[k]) for k in ("s", "e_r_tilde", "e_s_tilde")}
        arrays = {k: _frozen(getattr(res, k)) for k in TRAJECTORY_KEYS}
        return cls(success=status is Status.successful, status=status, message=summary["message"],
                   summary=summary, extra=extra, **arrays)

    def save(self, out_dir: str | Path, figures: bool = True) -> Path:
        """Write ``trajectory.npz``, ``summary.json`` and (``figures``) the PNG figures to ``out_dir``.

        Examples
        --------
        >>> import tempfile, dptco_sym
        >>> from dptco_sym.scenario import builtin_scenario_path
        >>> r = dptco_sym.simulate(builtin_scenario_path(), t_end=2.5)
        >>> d = r.save(tempfile.mkdtemp(), figures=False)
        >>> dptco_sym.load_result(d).t_end
        2.5
        """
        from .jsonio import dumps

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out / "trajectory.npz", **{k: getattr(self, k) for k in TRAJECTORY_KEYS},
                            **self.extra)
        (out / "summary.json").write_text(dumps(self.summary) + "\n", encoding="utf-8")
        if figures and len(self.t) > 1:
            self.plot(out)
        return out

    def plot(self, out_dir: str | Path | None = None) -> dict:
        """The paper's figures (``gradient``, ``formation`` for planar outputs) as Matplotlib figures;
        saved as PNG in ``out_dir`` (and closed) if given.

        Examples
        --------
        >>> import dptco_sym, matplotlib.pyplot as plt
        >>> from dptco_sym.scenario import builtin_scenario_path
        >>> figs = dptco_sym.simulate(builtin_scenario_path(), t_end=2.2).plot()
        >>> sorted(figs), [ax.get_xlabel() for ax in figs["gradient"].axes]
        (['formation', 'gradient'], ['', 't [s]'])
        >>> plt.close("all")
        """
        from . import plots

        return plots.paper_figures(self, out_dir)


def _message(status: Status, failure: str | None, summary: dict) -> str:
    if status is Status.successful:
        return (f"reached t_end = {summary['t_end']:g} (T + t0 - {summary['closest_to_T']:.3g} before the switch)"
                if summary.get("closest_to_T") is not None else f"reached t_end = {summary['t_end']:g}")
    return failure or status.value


# ------------------------------------------------------------------ inputs
def _scenario(scenario) -> Scenario:
    from .system import NetworkedSystem

    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, NetworkedSystem):
        return scenario.scenario
    if isinstance(scenario, (str, Path)):
        return load_scenario(scenario)
    raise TypeError(f"expected a scenario path, a Scenario or a NetworkedSystem, got {type(scenario).__name__}")


def _system(scenario):
    from .system import NetworkedSystem, build_system

    if isinstance(scenario, NetworkedSystem):
        return scenario
    return build_system(_scenario(scenario))


def load(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        A TOML scenario file (format: ``docs/scenario.md``).

    Returns
    -------
    Scenario
        The parsed, range-checked scenario (a frozen dataclass).

    Raises
    ------
    ScenarioError
        The file is missing, is not TOML, or a key is unknown, missing or out of range;
        the message names the file and the key.

    Examples
    --------
    >>> import dptco_sym
    >>> from dptco_sym.scenario import builtin_scenario_path
    >>> sc = dptco_sym.load(builtin_scenario_path())
    >>> sc.name, sc.n_agents, sc.schedule.T, sc.simulation.t_end
    ('paper-six-robots', 6, 2.0, 5.0)
    """
    return load_scenario(path)


def simulate(scenario, *, t_end: float | None = None, method: str | None = None, t_eval=None,
             gains=None, rtol: float | None = None, atol: float | None = None, closest: float | None = None,
             progress: bool = False, **settings: Any) -> SimulationResult:
    """Run the closed loop from t0 through the prescribed time T to t_end.

    The scenario's ``[simulation]`` settings (``t_end``, ``rtol``, ``atol``, ``closest``) are used
    unless a keyword overrides them. After T + t0 the auxiliary states and theta_hat are frozen,
    tau = 0 and the arms move freely (``docs/paper-notes.md``).

    Parameters
    ----------
    scenario : str, Path, Scenario or NetworkedSystem
        What to simulate.
    t_end : float, optional
        End of the run; default the scenario's ``simulation.t_end``.
    method : {'scaled', 'physical', 'rk4'}, optional
        Default ``'scaled'`` (the mu-clock formulation that reaches T - closest).
    t_eval : sequence of float, optional
        Times included exactly in the output grid.
    gains : dptco_sym.system.Gains, optional
        Gains to use instead of the scenario's ``[gains]``.
    rtol, atol, closest : float, optional
        Integrator tolerances and the distance to T at which the scaled run switches.
    progress : bool, default False
        Progress bar on stderr.
    **settings
        Any other field of :class:`dptco_sym.simulate.SimulationSettings` (``max_num_steps``,
        ``jit``, ``newton_scheme``, ``physical_stop``, ``rk4_step``, ...).

    Returns
    -------
    SimulationResult
        ``success`` is False when the integration failed; the arrays then hold the partial run and
        ``message`` says why.

    Raises
    ------
    ScenarioError
        A bad scenario, or ``t_end`` not after t0.

    Examples
    --------
    >>> import dptco_sym
    >>> from dptco_sym.scenario import builtin_scenario_path
    >>> r = dptco_sym.simulate(builtin_scenario_path(), t_end=2.5)
    >>> r.success, r.status.name, float(r.t[-1])
    (True, 'successful', 2.5)
    >>> bool(r.error_at_T < 1e-20)
    True
    """
    from .simulate import SimulationSettings
    from .simulate import simulate as _simulate

    system = _system(scenario)
    t0 = system.scenario.schedule.t0
    if t_end is not None and not (isinstance(t_end, (int, float)) and t_end > t0):
        raise ScenarioError("dptco_sym.simulate", "t_end", f"an end time after t0 = {t0:g}", t_end)
    opts = dict(settings, t_end=t_end, method=method, rtol=rtol, atol=atol, closest=closest, progress=progress)
    sim_settings = SimulationSettings.from_scenario(system.scenario, **opts)
    try:
        res = _simulate(system, sim_settings, t_eval=t_eval, gains=gains)
    except ComputationError as exc:
        if exc.partial is None:
            raise
        return SimulationResult.from_simulation(exc.partial, exc.reason)
    return SimulationResult.from_simulation(res)


def verify(scenario, gains=None):
    """Design constants and the conditions DC1-DC4 and the small-gain test for the scenario's gains.

    Parameters
    ----------
    scenario : str, Path, Scenario or NetworkedSystem
    gains : dptco_sym.system.Gains, optional
        Gains to check instead of the scenario's.

    Returns
    -------
    dptco_sym.verify.Verification
        ``constants``, ``conditions`` and ``certified``; ``to_dict()`` is the ``verify --json``
        document (``docs/cli.md``).

    Examples
    --------
    >>> import dptco_sym
    >>> from dptco_sym.scenario import builtin_scenario_path
    >>> doc = dptco_sym.verify(builtin_scenario_path()).to_dict()
    >>> doc["conditions"]["DC1"]["holds"], doc["conditions"]["DC2"]["holds"], doc["certified"]
    (True, False, False)
    """
    from .verify import verify as _verify

    return _verify(_system(scenario), gains)


def design(scenario, *, margin: float = 0.01, objective: str = "k2", iota: float | None = None,
           k2_cap: float | None = None, **settings: Any):
    """Gains that satisfy DC1-DC4 with a relative margin, by an NLP solved with Ipopt.

    Parameters
    ----------
    scenario : str, Path, Scenario or NetworkedSystem
    margin : float, default 0.01
        Relative margin on every strict inequality (``iota >= 2 (1 + margin)``, ...).
    objective : {'k2', 'k1', 'sigma', 'c'}, default 'k2'
        Minimise ``max_i`` of this gain; ``'c'`` needs ``k2_cap``.
    iota : float, optional
        Fix iota (> 2) instead of optimising it.
    k2_cap : float, optional
        Upper bound on ``max_i k2^i``.
    **settings
        Further fields of :class:`dptco_sym.design.DesignSettings`.

    Returns
    -------
    dptco_sym.design.DesignResult
        ``gains``, ``c_star``, ``verification`` and the ``solver`` report; ``to_dict()`` is the
        ``design --json`` document.

    Raises
    ------
    ComputationError
        Ipopt did not converge.

    Examples
    --------
    >>> import dptco_sym
    >>> from dptco_sym.scenario import builtin_scenario_path
    >>> d = dptco_sym.design(builtin_scenario_path())
    >>> bool(d.gains.iota >= 2.02 - 1e-9), d.to_dict()["verification"]["conditions"]["DC2"]["holds"]
    (True, True)
    """
    from .design import DesignSettings, design_gains
    from .verify import problem_constants

    ds = DesignSettings(margin=margin, objective=objective, iota=iota, k2_cap=k2_cap, **settings)
    return design_gains(problem_constants(_system(scenario)), ds)


def certify(scenario, *, frontier: bool = True, frontier_gains=("c", "k1", "k2", "sigma"),
            progress: bool = False, **options: Any):
    """Check the paper's claims (Lemma 3's sandwich bounds and derivative inequalities) on a scenario.

    Symbolic and exact checks are reported as such; checks resting on sampling and a numeric
    optimisation are labelled ``sampled+ipopt`` (validated, not certified).

    Parameters
    ----------
    scenario : str, Path, Scenario or NetworkedSystem
    frontier : bool, default True
        Also bisect the smallest common factor on the gains that still converges at T
        (several simulations; the slowest part).
    frontier_gains : tuple of str, default ('c', 'k1', 'k2', 'sigma')
        Gains the frontier factor multiplies.
    progress : bool, default False
        Progress bars on stderr.
    **options
        ``samples``, ``starts``, ``radius`` of :func:`dptco_sym.certify.certify`.

    Returns
    -------
    dptco_sym.certify.CertifyReport
        ``claims``, ``trajectory``, ``frontier``, ``certified``; ``to_dict()`` is the
        ``certify --json`` document.

    Examples
    --------
    >>> import dptco_sym
    >>> from dptco_sym.scenario import builtin_scenario_path
    >>> rep = dptco_sym.certify(builtin_scenario_path(), frontier=False, samples=50, starts=1)
    >>> {c["name"]: c["holds"] for c in rep.to_dict()["claims"]}["U_equals_V"]
    False
    """
    from .certify import certify as _certify

    return _certify(_system(scenario), with_frontier=frontier, frontier_gains=tuple(frontier_gains),
                    progress=progress, **options)


def regressor(scenario, format: str = "json"):
    """The symbolic regressor Omega with M(q) x1 + C(q, qdot) x2 = Omega(q, qdot, x1, x2) theta.

    Parameters
    ----------
    scenario : str, Path, Scenario or NetworkedSystem
    format : {'json', 'latex', 'c', 'python', 'casadi'}, default 'json'
        ``'json'`` returns the ``regressor --format json`` document as a dict, ``'casadi'`` a
        ``casadi.Function``, the others the source text.

    Returns
    -------
    dict, str or casadi.Function

    Raises
    ------
    ScenarioError
        The model violates Property 1 or 2 (the message says which).

    Examples
    --------
    >>> import dptco_sym
    >>> from dptco_sym.scenario import builtin_scenario_path
    >>> doc = dptco_sym.regressor(builtin_scenario_path())
    >>> doc["parameters"], doc["skew_symmetric"], len(doc["regressor"]), len(doc["regressor"][0])
    (['p1', 'p2', 'p3'], True, 2, 3)
    """
    from .model import build_model

    formats = ("json", "latex", "c", "python", "casadi")
    if format not in formats:
        raise ValueError(f"format must be one of {formats}, got {format!r}")
    sc = _scenario(scenario)
    try:
        model, _ = build_model(sc.model)
    except ModelError as exc:
        raise ScenarioError(sc.path, "model", f"a model satisfying Properties 1-2 ({exc})") from None
    if hasattr(model, "export_json"):   # exports as ELModel methods
        export = getattr(model, f"export_{format}")
    else:                               # exports as functions of dptco_sym.export
        from . import export as exports

        export = functools.partial(getattr(exports, f"export_{format}"), model)
    if format == "json":
        return json.loads(export())
    return export()


def load_result(out_dir: str | Path) -> SimulationResult:
    """Read a run written by ``dptco simulate --out DIR`` or :meth:`SimulationResult.save`.

    Parameters
    ----------
    out_dir : str or Path
        Directory holding ``trajectory.npz`` and ``summary.json``.

    Returns
    -------
    SimulationResult
        The same object :func:`simulate` returned (status and message from ``summary.json``).

    Raises
    ------
    ScenarioError
        A file is missing or lacks a key.

    Examples
    --------
    >>> import tempfile, dptco_sym
    >>> from dptco_sym.scenario import builtin_scenario_path
    >>> r = dptco_sym.simulate(builtin_scenario_path(), t_end=2.5)
    >>> back = dptco_sym.load_result(r.save(tempfile.mkdtemp(), figures=False))
    >>> back.success, back.y.shape == r.y.shape, bool((back.y == r.y).all())
    (True, True, True)
    """
    out = Path(out_dir)
    npz_path, summary_path = out / "trajectory.npz", out / "summary.json"
    for p in (npz_path, summary_path):
        if not p.is_file():
            raise ScenarioError(str(p), "<file>", "a file written by dptco simulate --out; not found")
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ScenarioError(str(summary_path), "<file>", f"a JSON document ({exc})") from None
    for key in ("T", "t0", "t_end", "method"):
        if key not in summary:
            raise ScenarioError(str(summary_path), key, "this key of summary.json; it is missing")
    with np.load(npz_path) as data:
        missing = [k for k in TRAJECTORY_KEYS if k not in data.files]
        if missing:
            raise ScenarioError(str(npz_path), missing[0], "this array of trajectory.npz; it is missing")
        arrays = {k: _frozen(data[k]) for k in TRAJECTORY_KEYS}
        extra = {k: _frozen(data[k]) for k in ("s", "e_r_tilde", "e_s_tilde") if k in data.files}
    if "status" in summary:
        try:
            status = Status(summary["status"])
        except ValueError:
            raise ScenarioError(str(summary_path), "status",
                                f"one of {', '.join(s.value for s in Status)}", summary["status"]) from None
    else:
        status = Status.from_failure(summary.get("failure"))
    message = summary.get("message") or _message(status, summary.get("failure"), summary)
    return SimulationResult(success=status is Status.successful, status=status, message=message,
                            summary=summary, extra=extra, **arrays)
