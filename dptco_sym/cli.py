"""The ``dptco`` command line (CONTRACT.md section 2): argument parsing and printing only.

Exit codes: 0 success, 2 bad input (message on stderr naming file and key),
1 failed computation (readable reason; partial results kept).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import ComputationError, ModelError, ScenarioError


def _load(path: str):
    from .scenario import load_scenario
    from .system import build_system

    return build_system(load_scenario(path))


def _print_json(doc) -> None:
    from .jsonio import dumps

    sys.stdout.write(dumps(doc) + "\n")


# ------------------------------------------------------------------ verbs
def cmd_regressor(args) -> int:
    from .model import build_model
    from .scenario import load_scenario

    sc = load_scenario(args.scenario)
    try:
        model, _ = build_model(sc.model)
    except ModelError as exc:
        raise ScenarioError(sc.path, "model", f"a model satisfying Properties 1-2 ({exc})") from None
    if args.format == "json":
        sys.stdout.write(model.export_json() + "\n")
    elif args.format == "latex":
        sys.stdout.write(model.export_latex())
    elif args.format == "c":
        sys.stdout.write(model.export_c())
    elif args.format == "python":
        sys.stdout.write(model.export_python())
    elif args.format == "casadi":
        sys.stdout.write(model.export_casadi().serialize() + "\n")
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
    return 0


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
                              k2_cap=args.k2_cap)
    result = design_gains(problem_constants(system), settings)
    if args.write:
        write_designed_scenario(system.scenario, result, args.write)
    if args.json:
        _print_json(result.to_dict())
    else:
        g = result.gains
        print(f"Designed gains for {system.scenario.name} (objective: smallest max {args.objective}, margin {args.margin})")
        print(f"  c      = {g.c:.10g}   (c* = {result.c_star:.10g})")
        print(f"  iota   = {g.iota:.10g}")
        for name, arr in (("k1", g.k1), ("k2", g.k2), ("sigma", g.sigma)):
            vals = sorted(set(f"{x:.10g}" for x in arr))
            print(f"  {name:<6} = {', '.join(vals)}")
        print(f"  Ipopt: {result.solver['status']} in {result.solver['iterations']} iterations")
        print()
        print(format_table(result.verification))
        if args.write:
            print(f"\nwrote {args.write}")
    return 0


def write_designed_scenario(sc, result, out: str) -> None:
    """The scenario file with its [gains] replaced by the designed ones."""
    import tomli_w

    doc = json.loads(json.dumps(sc.raw))
    g = result.gains
    doc["gains"] = {"c": g.c, "iota": g.iota, "k1": g.k1.tolist(), "k2": g.k2.tolist(),
                    "sigma": g.sigma.tolist()}
    doc["name"] = f"{sc.name}-designed"
    Path(out).write_text("# written by dptco design\n" + tomli_w.dumps(doc), encoding="utf-8")


def cmd_simulate(args) -> int:
    from .simulate import SimulationSettings, simulate, write_outputs

    system = _load(args.scenario)
    t_eval = _parse_t_eval(args.t_eval)
    if (args.newton_scheme or "").startswith("block") and args.method != "scaled":
        raise ScenarioError("command line", "--newton-scheme",
                            "direct, gmres, bcgstab, tfqmr or auto with --method physical or rk4 (the block "
                            "schemes use the scaled method's per-agent structure)", args.newton_scheme)
    settings = SimulationSettings.from_scenario(system.scenario, method=args.method,
                                                physical_stop=args.stop_distance, progress=not args.quiet,
                                                rk4_step=args.h, max_num_steps=args.max_steps,
                                                jit=args.jit or None, linear_solver=args.linear_solver,
                                                newton_scheme=args.newton_scheme)
    out = Path(args.out)
    try:
        result = simulate(system, settings, t_eval=t_eval)
    except ComputationError as exc:
        if exc.partial is not None:
            write_outputs(exc.partial, out)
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
    if not text:
        return None
    try:
        return sorted(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ScenarioError("<command line>", "--t-eval", "comma-separated times, e.g. 0.5,1.0,1.5", text) from None


def cmd_reproduce(args) -> int:
    from .reproduce import reproduce

    return reproduce(Path(args.out), progress=not args.quiet)


def cmd_batch(args) -> int:
    from .batch import make_runs, run_batch
    from .scenario import load_scenario

    sc = load_scenario(args.scenario)       # validate once up front (exit 2 on a bad file)
    if args.runs < 1:
        raise ScenarioError("<command line>", "--runs", "a positive number of runs", args.runs)
    runs = make_runs(sc.raw, args.runs, vary=args.vary, seed=args.seed, spread=args.spread, method=args.method)
    res = run_batch(runs, workers=args.workers, out=args.out, progress=not args.quiet)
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
        raise ScenarioError("<command line>", "--frontier-gains", f"a comma-separated subset of {', '.join(GAIN_NAMES)}",
                            args.frontier_gains)
    system = _load(args.scenario)
    report = certify(system, frontier_gains=which, progress=not args.quiet and not args.json)
    if args.out:
        write_report(report, system, Path(args.out))
    if args.json:
        _print_json(report.to_dict())
    else:
        print(report.summary_text())
        if args.out:
            print(f"report written to {Path(args.out) / 'report.md'}")
    return 0


def cmd_check_certificate(args) -> int:
    from .tight import cmd_check_certificate as check
    return check(args)


# ------------------------------------------------------------------ parser
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dptco", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="verb", required=True)

    r = sub.add_parser("regressor", help="symbolic regressor export")
    r.add_argument("scenario")
    r.add_argument("--format", choices=["json", "latex", "c", "python", "casadi"], default="json")
    r.set_defaults(func=cmd_regressor)

    v = sub.add_parser("verify", help="constants and DC1-DC4 for the scenario's gains")
    v.add_argument("scenario")
    v.add_argument("--json", action="store_true")
    v.set_defaults(func=cmd_verify)

    d = sub.add_parser("design", help="certified gains by NLP (Ipopt)")
    d.add_argument("scenario")
    d.add_argument("--json", action="store_true")
    d.add_argument("--margin", type=float, default=0.01)
    d.add_argument("--write", metavar="OUT.toml")
    d.add_argument("--objective", choices=["k2", "k1", "sigma", "c"], default="k2",
                   help="minimise max_i of this gain (default k2); 'c' needs --k2-cap")
    d.add_argument("--iota", type=float, help="fix iota (> 2) instead of optimising it")
    d.add_argument("--k2-cap", type=float, help="upper bound on max_i k2 (objective c)")
    d.add_argument("--certificate", choices=["paper", "tight"], default="paper",
                   help="design on DC1-DC4 (paper, default) or on the tight LMI certificate")
    d.add_argument("--write-certificate", metavar="CERT.json", help="store the tight certificate (with tight)")
    d.set_defaults(func=cmd_design)

    s = sub.add_parser("simulate", help="closed-loop run")
    s.add_argument("scenario")
    s.add_argument("--out", required=True)
    s.add_argument("--t-eval", help="comma-separated times included exactly in the output grid")
    s.add_argument("--method", choices=["scaled", "physical", "rk4"], default="scaled")
    s.add_argument("--stop-distance", type=float, default=1e-3,
                   help="physical/rk4: stop this far before T (default 1e-3)")
    s.add_argument("--h", type=float, default=1e-5, help="rk4 step (default 1e-5)")
    s.add_argument("--max-steps", type=int, help="CVODES steps allowed per segment (default 200000)")
    s.add_argument("--jit", action="store_true",
                   help="compile the vector field and its Jacobian to C (cached by expression hash)")
    s.add_argument("--linear-solver", help="CasADi linear solver for CVODES' Newton systems (default qr)")
    s.add_argument("--newton-scheme",
                   choices=["auto", "direct", "block", "block-direct", "gmres", "bcgstab", "tfqmr"],
                   help="Newton linear algebra: direct factorisation, block (GMRES preconditioned by the "
                        "per-agent block diagonal, compiled), block-direct, or unpreconditioned Krylov "
                        "(default auto: direct below 200 states, block-direct from there)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_simulate)

    rp = sub.add_parser("reproduce", help="the paper's example end to end")
    rp.add_argument("--out", default="out/reproduce")
    rp.add_argument("--quiet", action="store_true")
    rp.set_defaults(func=cmd_reproduce)

    b = sub.add_parser("batch", help="many runs of one scenario in parallel (local processes)")
    b.add_argument("scenario")
    b.add_argument("--out", required=True)
    b.add_argument("--runs", type=int, default=10)
    b.add_argument("--vary", choices=["initial", "theta", "gains", "none"], default="initial")
    b.add_argument("--spread", type=float, default=1.0)
    b.add_argument("--seed", type=int, default=0)
    b.add_argument("--workers", type=int, help="processes (default: all cores)")
    b.add_argument("--method", choices=["scaled", "physical", "rk4"], default="scaled")
    b.add_argument("--quiet", action="store_true")
    b.set_defaults(func=cmd_batch)

    c = sub.add_parser("certify", help="check the paper's claims on the scenario")
    c.add_argument("scenario")
    c.add_argument("--json", action="store_true")
    c.add_argument("--out")
    c.add_argument("--frontier-gains", default="c,k1,k2,sigma",
                   help="gains the frontier factor multiplies (default all: c,k1,k2,sigma)")
    c.add_argument("--quiet", action="store_true")
    c.add_argument("--certificate", choices=["paper", "tight"], default="paper",
                   help="design the frontier ratio is computed against (default paper)")
    c.set_defaults(func=cmd_certify)

    cc = sub.add_parser("check-certificate", help="re-verify a stored tight certificate")
    cc.add_argument("scenario")
    cc.add_argument("certificate", metavar="CERT.json")
    cc.add_argument("--json", action="store_true")
    cc.set_defaults(func=cmd_check_certificate)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ComputationError as exc:
        print(f"failed: {exc.reason}", file=sys.stderr)
        if exc.partial is not None and getattr(args, "json", False):
            doc = exc.partial.to_dict() if hasattr(exc.partial, "to_dict") else None
            if doc is not None:
                doc["error"] = exc.reason
                _print_json(doc)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
