"""The ``dptco`` command line: argument parsing and printing only (reference: docs/cli.md).

Exit codes: 0 success, 1 failed computation (readable reason; partial results kept),
2 bad input (one line on stderr naming the file or flag, the key, what was expected),
3 negative verdict of ``verify --strict`` or ``certify --strict``.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from . import __version__
from .errors import ComputationError, ModelError, ScenarioError

EXIT_NOT_CERTIFIED = 3  #: verify/certify --strict: the verdict is negative
JSON_HELP = "print one JSON document on stdout (keys: docs/cli.md; default: a readable table)"


def _symbolic_budget(sc):
    """The time budget of a custom model's symbolic derivation (built-in models: none)."""
    from .validate import SYMBOLIC_BUDGET_S, time_budget

    seconds = _SYMBOLIC_BUDGET[0] if sc.model.kind == "custom" else None
    return time_budget(seconds if seconds is not None else SYMBOLIC_BUDGET_S if sc.model.kind == "custom"
                       else None, "model: the symbolic derivation of the custom model",
                       "simplify the mass-matrix expressions, or raise the budget with --symbolic-budget "
                       "SECONDS (0: none)")


_SYMBOLIC_BUDGET = [None]   # set by main() from --symbolic-budget


def _load(path: str):
    from .scenario import load_scenario
    from .system import build_system

    sc = load_scenario(path)
    with _symbolic_budget(sc):
        return build_system(sc)


def _print_json(doc) -> None:
    from .jsonio import dumps

    sys.stdout.write(dumps(doc) + "\n")


# ------------------------------------------------------------------ verbs
def cmd_regressor(args) -> int:
    from .export import render
    from .model import build_model
    from .scenario import load_scenario

    sc = load_scenario(args.scenario)
    try:
        with _symbolic_budget(sc):
            model, _ = build_model(sc.model)
    except ModelError as exc:
        raise ScenarioError(sc.path, "model", f"a model satisfying Properties 1-2 ({exc})") from None
    sys.stdout.write(render(model, args.format))
    return 0


def cmd_verify(args) -> int:
    from .verify import format_table, verify

    system = _load(args.scenario)
    v = verify(system)
    if args.json:
        _print_json(v.to_dict())
    else:
        print(f"Scenario {system.scenario.name} ({system.scenario.path})")
        print(format_table(v))
    return EXIT_NOT_CERTIFIED if args.strict and not v.certified else 0


def cmd_design(args) -> int:
    if args.certificate == "tight" or args.write_certificate:
        from .tight import cmd_design_tight
        return cmd_design_tight(args)
    from .design import DesignSettings, design_gains
    from .verify import format_table, problem_constants

    if args.iota is not None and args.iota <= 2.0:
        raise ScenarioError("<command line>", "--iota", "a value > 2 (DC1)", args.iota)
    if not 0 < args.margin < 10:
        raise ScenarioError("<command line>", "--margin", "a relative margin in (0, 10)", args.margin)
    if args.objective == "c" and args.k2_cap is None:
        raise ScenarioError("<command line>", "--k2-cap",
                            "a cap on max_i k2 with --objective c (the infimum of c is not attained)")
    system = _load(args.scenario)
    settings = DesignSettings(margin=args.margin, objective=args.objective, iota=args.iota,
                              k2_cap=args.k2_cap, conditions=args.conditions)
    result = design_gains(problem_constants(system), settings)
    if args.write:
        write_designed_scenario(system.scenario, result, args.write)
    if args.json:
        _print_json(result.to_dict())
    else:
        g = result.gains
        print(f"Designed gains for {system.scenario.name} (objective: smallest max {args.objective}, margin "
              f"{args.margin}, on the {args.conditions} conditions)")
        print_gains(g, f"c* = {result.c_star:.10g}")
        print(f"  Ipopt: {result.solver['status']} in {result.solver['iterations']} iterations")
        print()
        print(format_table(result.verification))
        if args.write:
            print(f"\nwrote {args.write}")
    return 0


def print_gains(g, c_note: str) -> None:
    """The designed gains, one line each (distinct values per agent), c with a note on its rate."""
    print(f"  c      = {g.c:.10g}   ({c_note})")
    print(f"  iota   = {g.iota:.10g}")
    for name, arr in (("k1", g.k1), ("k2", g.k2), ("sigma", g.sigma)):
        print(f"  {name:<6} = {', '.join(sorted({f'{x:.10g}' for x in arr}))}")


def write_designed_scenario(sc, result, out: str) -> None:
    """Copy the scenario file to ``out`` with only the values of its ``[gains]`` keys replaced.

    The file is edited with tomlkit, so comments, key order, layout and the scenario's name are
    kept byte for byte; a gain given as one number stays one number when the designed values of
    all agents are equal, and becomes one entry per agent otherwise.
    """
    import tomlkit

    g = result.gains
    designed = {"c": float(g.c), "iota": float(g.iota), "k1": [float(x) for x in g.k1],
                "k2": [float(x) for x in g.k2], "sigma": [float(x) for x in g.sigma]}
    source = Path(sc.path)
    try:
        text = source.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(str(source), "<file>", f"a readable scenario file to edit ({exc})") from None
    doc = tomlkit.parse(text)
    gains = doc["gains"]
    for key, value in designed.items():
        if isinstance(value, list) and not isinstance(gains.get(key), list) and len(set(value)) == 1:
            value = value[0]
        gains[key] = value
    from .jsonio import write_text_atomic

    try:
        write_text_atomic(out, tomlkit.dumps(doc))
    except OSError as exc:
        raise ScenarioError(out, "--write", f"a writable path ({exc})") from None


def cmd_simulate(args) -> int:
    from .errors import Interrupted
    from .simulate import SimulationSettings, simulate, write_outputs

    system = _load(args.scenario)
    t_eval = _parse_t_eval(args.t_eval)
    if (args.newton_scheme or "").startswith("block") and args.method != "scaled":
        raise ScenarioError("command line", "--newton-scheme",
                            "direct, gmres, bcgstab, tfqmr or auto with --method physical or rk4 (the block "
                            "schemes use the scaled method's per-agent structure)", args.newton_scheme)
    if args.t_end is not None and not args.t_end > system.scenario.schedule.t0:
        raise ScenarioError("<command line>", "--t-end",
                            f"an end time after t0 = {system.scenario.schedule.t0:g}", args.t_end)
    settings = SimulationSettings.from_scenario(system.scenario, t_end=args.t_end, method=args.method,
                                                physical_stop=args.stop_distance, progress=not args.quiet,
                                                rk4_step=args.h, max_num_steps=args.max_steps,
                                                jit=args.jit or None, linear_solver=args.linear_solver,
                                                newton_scheme=args.newton_scheme)
    out = Path(args.out)
    try:
        result = simulate(system, settings, t_eval=t_eval)
    except (ComputationError, Interrupted) as exc:
        if exc.partial is not None:
            write_outputs(exc.partial, out)   # summary.json says "incomplete": true
            print(f"partial trajectory written to {out}", file=sys.stderr)
        raise
    write_outputs(result, out)
    s = result.summary()
    print(f"{settings.method}: reached T - {s['closest_to_T']:.3g}, error at T {_fmt(s['error_at_T'])}, "
          f"error at t_end {_fmt(s['error_at_t_end'])}, max |tau| {s['tau_max']:.4g}, "
          f"{s['nsteps']} steps in {s['wall_s']:.2f} s; wrote {out}")
    return 0


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def _parse_t_eval(text: str | None):
    from .validate import parse_t_eval

    return parse_t_eval(text)


def cmd_reproduce(args) -> int:
    from .reproduce import reproduce

    return reproduce(Path(args.out), progress=not args.quiet)


def cmd_batch(args) -> int:
    from .batch import make_runs, run_batch
    from .scenario import load_scenario

    sc = load_scenario(args.scenario)       # validate once up front (exit 2 on a bad file)
    if args.runs < 1:
        raise ScenarioError("<command line>", "--runs", "a positive number of runs", args.runs)
    from .errors import Interrupted
    from .jsonio import write_json_atomic

    runs = make_runs(sc.raw, args.runs, vary=args.vary, seed=args.seed, spread=args.spread, method=args.method)
    try:
        res = run_batch(runs, workers=args.workers, out=args.out, progress=not args.quiet)
    except Interrupted as exc:
        done = exc.partial.results if exc.partial is not None else []
        write_json_atomic(Path(args.out) / "batch.json", {
            "incomplete": True, "n_runs": len(runs), "n_done": len(done), "n_ok": sum(d["ok"] for d in done),
            "message": f"interrupted by {exc.signal_name}; results.jsonl holds the {len(done)} finished runs"})
        raise
    write_json_atomic(Path(args.out) / "batch.json", {"incomplete": False, "n_runs": len(runs),
                                                      "n_done": len(res.results), "n_ok": res.n_ok})
    walls = [d["wall_s"] for d in res.results if d.get("wall_s")]
    print(f"{res.n_ok} of {len(res.results)} runs succeeded ({res.n_failed} failed) in {res.wall_s:.1f} s "
          f"({sum(walls):.1f} s of run time); results in {Path(args.out) / 'results.jsonl'}")
    for d in res.results:
        if not d["ok"]:
            print(f"  run {d['index']} ({d['label']}): {d['error']}", file=sys.stderr)
    return 0 if res.n_failed == 0 else 1


def cmd_certify(args) -> int:
    if args.certificate == "tight":
        from .tight import cmd_certify_tight
        return cmd_certify_tight(args)
    from .certify import GAIN_NAMES, certify, write_report

    which = tuple(x.strip() for x in args.frontier_gains.split(",") if x.strip())
    if not which or set(which) - set(GAIN_NAMES):
        raise ScenarioError("<command line>", "--frontier-gains",
                            f"a comma-separated subset of {', '.join(GAIN_NAMES)}",
                            args.frontier_gains)
    from .errors import as_interrupt

    system = _load(args.scenario)
    try:
        report = certify(system, frontier_gains=which, progress=not args.quiet and not args.json)
    except BaseException as exc:   # SIGINT/SIGTERM: a certify.json marked incomplete
        intr = as_interrupt(exc)
        if intr is None or not args.out:
            raise
        from .jsonio import write_json_atomic

        partial = getattr(intr, "partial", None)
        doc = {"incomplete": True, "certified": None, "scenario": system.scenario.path,
               "message": f"interrupted by {intr.signal_name} before the report was complete",
               "simulation": partial.summary() if hasattr(partial, "summary") else None}
        write_json_atomic(Path(args.out) / "certify.json", doc)
        raise intr.with_partial(doc) from None
    if args.out:
        write_report(report, system, Path(args.out))
    if args.json:
        _print_json(report.to_dict())
    else:
        print(report.summary_text())
        if args.out:
            print(f"report written to {Path(args.out) / 'report.md'}")
    return EXIT_NOT_CERTIFIED if args.strict and not report.certified else 0


def cmd_check_certificate(args) -> int:
    from .tight import cmd_check_certificate as check
    return check(args)


# ------------------------------------------------------------------ parser
class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows "(default: X)" after every option that has a value default; the options whose
    default is "not given" say in their help what happens then."""

    def _get_help_string(self, action):
        if action.default is None or isinstance(action.default, bool) or action.default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


def _parser(sub, name: str, help: str, description: str):
    return sub.add_parser(name, help=help, description=description, formatter_class=_HelpFormatter)


def _scenario_arg(p) -> None:
    p.add_argument("scenario", help="scenario file (TOML; every key is described in docs/scenario.md)")


def _quiet_arg(p, what: str = "progress bars") -> None:
    p.add_argument("--quiet", action="store_true", help=f"no {what} on stderr (default: shown)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dptco", formatter_class=_HelpFormatter,
        description="Design and verify distributed prescribed-time convex optimisation (DPTCO) "
                    "controllers for networks of Euler-Lagrange robots.",
        epilog="Exit codes: 0 success; 1 failed computation (partial results kept); 2 bad input "
               "(one line on stderr naming the file or flag and the key); 3 negative verdict with "
               "verify/certify --strict; 130/143 interrupted by SIGINT/SIGTERM. Reference: docs/cli.md.")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")

    r = _parser(sub, "regressor", "symbolic regressor export",
                "Derive C(q, qdot) from the mass matrix, check Properties 1-2 and print the regressor "
                "Omega with M(q) x1 + C(q, qdot) x2 = Omega(q, qdot, x1, x2) theta.")
    _scenario_arg(r)
    r.add_argument("--format", choices=["json", "latex", "c", "python", "casadi"], default="json",
                   help="json: expressions as strings; latex; c: C99 function; python: NumPy module; "
                        "casadi: a serialised casadi.Function")
    r.set_defaults(func=cmd_regressor)

    v = _parser(sub, "verify", "constants and DC1-DC4 for the scenario's gains",
                "Compute the design constants of the scenario and check DC1-DC4 and the small-gain "
                "test for its [gains].")
    _scenario_arg(v)
    v.add_argument("--json", action="store_true", help=JSON_HELP)
    v.add_argument("--strict", action="store_true",
                   help="exit 3 when the gains are not certified (default: exit 0 with either verdict)")
    v.set_defaults(func=cmd_verify)

    d = _parser(sub, "design", "certified gains by NLP (Ipopt)",
                "Find gains satisfying DC1-DC4 (the corrected ones by default) with a relative margin on "
                "every strict inequality, "
                "minimising max_i of one gain.")
    _scenario_arg(d)
    d.add_argument("--json", action="store_true", help=JSON_HELP)
    d.add_argument("--margin", type=float, default=0.01,
                   help="relative margin on every strict inequality, in (0, 10)")
    d.add_argument("--write", metavar="OUT.toml",
                   help="copy the scenario to OUT.toml with only the [gains] values replaced "
                        "(comments, order and name kept; default: write nothing)")
    d.add_argument("--objective", choices=["k2", "k1", "sigma", "c"], default="k2",
                   help="minimise max_i of this gain; 'c' needs --k2-cap")
    d.add_argument("--iota", type=float, help="fix iota (> 2) instead of optimising it (default: optimised)")
    d.add_argument("--k2-cap", type=float, help="upper bound on max_i k2 (default: none; required with --objective c)")
    d.add_argument("--conditions", choices=["corrected", "paper"], default="corrected",
                   help="design on the corrected DC1-DC4 (sound) or on the ones printed in the paper")
    d.add_argument("--certificate", choices=["paper", "tight"], default="paper",
                   help="design on DC1-DC4 in closed form (paper) or on the tight LMI certificate (tight)")
    d.add_argument("--write-certificate", metavar="CERT.json",
                   help="store the tight certificate (with --certificate tight; default: not stored)")
    d.set_defaults(func=cmd_design)

    s = _parser(sub, "simulate", "closed-loop run",
                "Integrate the closed loop from t0 through the prescribed time T to t_end and write "
                "trajectory.npz, summary.json, gradient.png and formation.png to --out.")
    _scenario_arg(s)
    s.add_argument("--out", required=True, metavar="DIR", help="output directory (created if missing)")
    s.add_argument("--t-end", type=float, metavar="T_END",
                   help="end of the run in s (default: the scenario's simulation.t_end)")
    s.add_argument("--t-eval", metavar="T1,T2,...", help="comma-separated times included exactly in the output "
                                                         "grid (default: none)")
    s.add_argument("--method", choices=["scaled", "physical", "rk4"], default="scaled",
                   help="scaled: mu-clock formulation reaching T - simulation.closest; physical: CVODES in t; "
                        "rk4: the paper's fixed-step RK4")
    s.add_argument("--stop-distance", type=float, default=1e-3,
                   help="physical and rk4: stop this far before T, in s")
    s.add_argument("--h", type=float, default=1e-5, help="rk4 step in s")
    s.add_argument("--max-steps", type=int, help="CVODES steps allowed per segment (default 200000)")
    s.add_argument("--jit", action="store_true",
                   help="compile the vector field and its Jacobian to C, cached by expression hash "
                        "(default: CasADi's virtual machine)")
    s.add_argument("--linear-solver", help="CasADi linear solver for CVODES' Newton systems (default qr)")
    s.add_argument("--newton-scheme",
                   choices=["auto", "direct", "block", "block-direct", "gmres", "bcgstab", "tfqmr"],
                   help="Newton linear algebra: direct factorisation, block (GMRES preconditioned by the "
                        "per-agent block diagonal, compiled), block-direct, or unpreconditioned Krylov "
                        "(default auto: direct below 200 states, block-direct from there)")
    _quiet_arg(s, "progress bar")
    s.set_defaults(func=cmd_simulate)

    rp = _parser(sub, "reproduce", "the paper's example end to end",
                 "Verify the paper's gains, design certified gains, simulate through T and draw the "
                 "figures, on the built-in six-robot scenario.")
    rp.add_argument("--out", default="out/reproduce", metavar="DIR", help="output directory")
    _quiet_arg(rp)
    rp.set_defaults(func=cmd_reproduce)

    b = _parser(sub, "batch", "many runs of one scenario in parallel (local processes)",
                "Simulate variations of one scenario in parallel; every run's record (what was varied "
                "and its summary) is appended to DIR/results.jsonl as it finishes.")
    _scenario_arg(b)
    b.add_argument("--out", required=True, metavar="DIR", help="output directory for results.jsonl")
    b.add_argument("--runs", type=int, default=10, help="number of runs")
    b.add_argument("--vary", choices=["initial", "theta", "gains", "none"], default="initial",
                   help="initial: y(t0) + U(-spread, spread); theta: theta drawn uniformly in theta_bounds; "
                        "gains: c, k1, k2, sigma times 10^U(-spread, spread); none: identical copies")
    b.add_argument("--spread", type=float, default=1.0,
                   help="size of the variation (position offset in the output's unit, or decades of gain)")
    b.add_argument("--seed", type=int, default=0, help="seed of the random draws (same seed, same runs)")
    b.add_argument("--workers", type=int, help="processes (default: all cores)")
    b.add_argument("--method", choices=["scaled", "physical", "rk4"], default="scaled",
                   help="integration method of every run (see simulate --method)")
    _quiet_arg(b, "progress bar")
    b.set_defaults(func=cmd_batch)

    c = _parser(sub, "certify", "check the paper's claims on the scenario",
                "Check Lemma 3's identities, sandwich bounds and derivative inequalities on the scenario "
                "(symbolic, exact or sampled+ipopt, as labelled), along a trajectory, and the gain frontier.")
    _scenario_arg(c)
    c.add_argument("--json", action="store_true", help=JSON_HELP)
    c.add_argument("--out", metavar="DIR", help="write report.md with figures to DIR (default: no report)")
    c.add_argument("--frontier-gains", default="c,k1,k2,sigma", metavar="LIST",
                   help="comma-separated gains the frontier factor multiplies")
    c.add_argument("--strict", action="store_true",
                   help="exit 3 when the scenario's gains are not certified (default: exit 0 with either verdict)")
    c.add_argument("--certificate", choices=["paper", "tight"], default="paper",
                   help="the design the frontier ratio is computed against: on DC1-DC4 (paper) or tight")
    _quiet_arg(c)
    c.set_defaults(func=cmd_certify)

    cc = _parser(sub, "check-certificate", "re-verify a stored tight certificate",
                 "Re-verify every inequality of a tight certificate for the scenario's gains with the checker's "
                 "own eigenvalue (or exact rational) computations, not trusting the SDP solver. Exit 0 if all "
                 "hold, 1 naming a failing one and its margin, 2 on bad input.")
    _scenario_arg(cc)
    cc.add_argument("certificate", metavar="CERT.json", help="the certificate written by design --write-certificate")
    cc.add_argument("--json", action="store_true", help=JSON_HELP)
    cc.set_defaults(func=cmd_check_certificate)
    return p


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 2000 else text[:1997] + "..."


def _signal_handlers():
    """SIGINT and SIGTERM raise :class:`Interrupted` (a KeyboardInterrupt) in the main thread, so
    every verb stops at its next Python-level check, writes what it has, and exits 128 + signal."""
    import signal

    from .errors import Interrupted, note_signal

    def handler(signum, frame):
        note_signal(signum)
        raise Interrupted(signum)

    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError, OSError):   # not the main thread: keep Python's defaults
            old[sig] = signal.signal(sig, handler)
    return old


def main(argv=None) -> int:
    """Run one verb. Exit codes: 0 success, 1 failed computation or internal error, 2 bad input,
    130 / 143 interrupted by SIGINT / SIGTERM (partial results written where the verb has any)."""
    import signal

    from .errors import InputError, Interrupted, interrupt_signal

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    parser.add_argument("--debug", action="store_true",
                        help="show the Python traceback of an unexpected error (any position)")
    parser.add_argument("--symbolic-budget", type=float, metavar="SECONDS",
                        help="wall-clock budget of a custom model's symbolic derivation (default 50; 0: none)")
    from .errors import note_signal

    note_signal(None)
    _one_line_usage_errors(parser)
    old = _signal_handlers()
    args = None
    try:
        args = parser.parse_args(argv)
        from .validate import validate_args

        validate_args(args)
        _SYMBOLIC_BUDGET[0] = args.symbolic_budget
        return args.func(args)
    except ScenarioError as exc:
        _report(debug)
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except (InputError, ModelError) as exc:   # no file in the message: name the scenario
        _report(debug)
        where = getattr(args, "scenario", None) or "<input>"
        print(f"error: {where}: {_one_line(exc)}", file=sys.stderr)
        return 2
    except ComputationError as exc:
        _report(debug)
        from .errors import pending_signal

        if pending_signal() is not None:   # the failure is the interrupt (e.g. Ipopt stopped by it)
            sig = Interrupted(pending_signal())
            print(f"interrupted by {sig.signal_name}", file=sys.stderr)
            return sig.exit_code
        print(f"failed: {_one_line(exc.reason)}", file=sys.stderr)
        if exc.partial is not None and getattr(args, "json", False):
            doc = exc.partial.to_dict() if hasattr(exc.partial, "to_dict") else None
            if doc is not None:
                doc["error"] = exc.reason
                _print_json(doc)
        return 1
    except KeyboardInterrupt as exc:
        signum = interrupt_signal(exc)
        name = signal.Signals(signum).name if signum in signal.Signals._value2member_map_ else str(signum)
        _report(debug)
        print(f"interrupted by {name}" + ("; partial results written" if getattr(exc, "partial", None)
                                           is not None else ""), file=sys.stderr)
        return 128 + signum
    except ArithmeticError as exc:   # overflow of the problem constants for extreme but legal numbers
        _report(debug)
        print(f"failed: floating-point {type(exc).__name__} ({_one_line(exc)}) while computing with this "
              "scenario's numbers: they are too extreme for double precision (e.g. tiny edge weights or "
              "s1 + s2, a huge schedule constant); no result can be computed (rerun with --debug for the "
              "traceback)", file=sys.stderr)
        return 1
    except BrokenPipeError:   # e.g. `dptco regressor ... | head`
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - replaces stdout for the rest of the process
        return 1
    except SystemExit:
        raise
    except MemoryError:
        _report(debug)
        print("failed: out of memory (reduce the problem size; rerun with --debug for the traceback)",
              file=sys.stderr)
        return 1
    except BaseException as exc:   # a bug nobody found yet: still one line and exit 1
        _report(debug)
        from .errors import as_interrupt

        intr = as_interrupt(exc)
        if intr is not None:   # the signal surfaced through a C extension as a SystemError
            print(f"interrupted by {intr.signal_name}", file=sys.stderr)
            return intr.exit_code
        print(f"internal error: {type(exc).__name__}: {_one_line(exc)} (this is a bug in dptco; rerun with "
              "--debug for the traceback)", file=sys.stderr)
        return 1
    finally:
        _SYMBOLIC_BUDGET[0] = None
        for sig, h in old.items():
            with contextlib.suppress(ValueError, OSError, TypeError):
                signal.signal(sig, h)


def _one_line_usage_errors(parser: argparse.ArgumentParser) -> None:
    """argparse's usage errors as one line (exit code 2), naming the verb and pointing at --help."""
    def make(p):
        def error(message):
            print(f"error: <command line>: {p.prog}: {message} (see {p.prog} --help)", file=sys.stderr)
            raise SystemExit(2)
        return error

    stack = [parser]
    while stack:
        p = stack.pop()
        p.error = make(p)
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())


def _report(debug: bool) -> None:
    if debug:
        import traceback

        traceback.print_exc(file=sys.stderr)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
