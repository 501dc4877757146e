"""Batched simulations through any ``concurrent.futures.Executor``.

Each run is a variation of one scenario: initial positions, a draw of theta inside
theta_bounds, or a common factor on the gains. Local processes are the default; any
Executor can be passed instead (a Dask distributed ``Client`` is one, so the same code runs on
a cluster: ``run_batch(runs, executor=Client(...))``; Dask stays an optional extra).

Results are appended to ``results.jsonl`` as they arrive, so an interrupted batch keeps what
it finished; a failed run is recorded with its reason and does not sink the batch.
"""
from __future__ import annotations

import copy
import os
import time
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import as_interrupt
from .jsonio import append_line_durable, dumps

VARIATIONS = ("initial", "theta", "gains", "none")


@dataclass(frozen=True)
class BatchRun:
    """One run: the scenario document with overrides (all plain data, so it pickles)."""

    index: int
    scenario: dict
    label: str = ""
    method: str = "scaled"
    gain_scale: float = 1.0
    settings: dict = field(default_factory=dict)


def make_runs(scenario: dict, n_runs: int, vary: str = "initial", seed: int = 0, spread: float = 1.0,
              method: str = "scaled", settings: dict | None = None) -> list[BatchRun]:
    """``n_runs`` variations of a decoded scenario document.

    ``initial``: positions y(t0) perturbed uniformly by +-spread; ``theta``: true parameters drawn
    uniformly inside theta_bounds (per agent); ``gains``: factor 10^U(-spread, spread) on c, k1, k2, sigma;
    ``none``: identical copies (timing).
    """
    if vary not in VARIATIONS:
        raise ValueError(f"vary must be one of {VARIATIONS}")
    rng = np.random.default_rng(seed)
    runs = []
    N = scenario["network"]["n_agents"]
    for k in range(n_runs):
        doc = copy.deepcopy(scenario)
        scale, label = 1.0, vary
        if vary == "initial":
            y = np.array(doc["initial"]["y"], dtype=float)
            doc["initial"]["y"] = (y + rng.uniform(-spread, spread, size=y.shape)).tolist()
            doc["initial"].pop("varpi", None)
        elif vary == "theta":
            box = np.array(doc["model"]["theta_bounds"], dtype=float)
            boxes = box if box.ndim == 3 else np.repeat(box[None], N, axis=0)
            doc["model"]["theta"] = rng.uniform(boxes[..., 0], boxes[..., 1]).tolist()
        elif vary == "gains":
            scale = float(10 ** rng.uniform(-spread, spread))
            label = f"gains x {scale:.3g}"
        runs.append(BatchRun(k, doc, label, method, scale, dict(settings or {})))
    return runs


def run_one(run: BatchRun) -> dict:
    """Worker: parse, build, simulate; returns the summary (never raises)."""
    t0 = time.perf_counter()
    from .errors import ComputationError, ScenarioError
    from .scenario import parse_scenario
    from .simulate import SimulationSettings, simulate
    from .system import build_system

    doc = {"index": run.index, "label": run.label, "gain_scale": run.gain_scale, "pid": os.getpid()}
    try:
        sc = parse_scenario(run.scenario, f"<batch run {run.index}>")
        system = build_system(sc)
        settings = SimulationSettings.from_scenario(sc, method=run.method, **run.settings)
        res = simulate(system, settings, gains=system.gains.scaled(run.gain_scale))
        doc.update(ok=True, summary=res.summary())
    except ComputationError as exc:
        doc.update(ok=False, error=exc.reason,
                   summary=exc.partial.summary() if getattr(exc, "partial", None) is not None else None)
    except (ScenarioError, ValueError) as exc:
        doc.update(ok=False, error=str(exc), summary=None)
    except Exception as exc:  # a worker crash is one failed run, not a failed batch
        doc.update(ok=False, error=f"{type(exc).__name__}: {exc}", summary=None)
    doc["wall_s"] = time.perf_counter() - t0
    return doc


@dataclass(frozen=True)
class BatchResult:
    results: list
    wall_s: float
    n_ok: int
    n_failed: int
    out: str | None


def run_batch(runs: list[BatchRun], executor: Executor | None = None, workers: int | None = None,
              out: str | Path | None = None, progress: bool = True) -> BatchResult:
    """Run every ``BatchRun``; results stream to ``out/results.jsonl`` in completion order."""
    t0 = time.perf_counter()
    own = executor is None
    if own:   # workers ignore SIGINT: the parent stops them (a Ctrl-C reaches the whole process group)
        executor = ProcessPoolExecutor(max_workers=workers or os.cpu_count(), initializer=_ignore_sigint)
    sink = None
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        sink = open(out / "results.jsonl", "a", encoding="utf-8")
    bar = None
    if progress:
        from tqdm import tqdm
        import sys

        bar = tqdm(total=len(runs), desc="batch", unit="run", file=sys.stderr)
    results = []
    interrupted, completed = None, False
    try:
        futures = {executor.submit(run_one, r): r for r in runs}
        for fut in as_completed(futures):
            try:
                doc = fut.result()
            except Exception as exc:  # the executor itself lost the task (e.g. a killed worker)
                r = futures[fut]
                doc = {"index": r.index, "label": r.label, "ok": False, "error": f"executor: {exc}", "summary": None}
            results.append(doc)
            if sink:   # whole lines, flushed and synced: a kill never leaves half a line
                append_line_durable(sink, dumps(doc, indent=None))
            if bar:
                bar.update()
                bar.set_postfix(failed=sum(not d["ok"] for d in results))
        completed = True
    except (KeyboardInterrupt, SystemError) as exc:   # SIGINT/SIGTERM: keep the finished runs
        interrupted = as_interrupt(exc)
        if interrupted is None:
            raise
    finally:
        if bar:
            bar.close()
        if sink:
            sink.close()
        if own:
            if not completed:
                _stop_workers(executor)
            else:
                executor.shutdown(cancel_futures=True)
    results.sort(key=lambda d: d["index"])
    n_ok = sum(d["ok"] for d in results)
    res = BatchResult(results, time.perf_counter() - t0, n_ok, len(results) - n_ok, str(out) if out else None)
    if interrupted is not None:
        raise interrupted.with_partial(res)
    return res


def _ignore_sigint() -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)   # not the parent's handler (inherited by fork)


def _stop_workers(executor: ProcessPoolExecutor) -> None:
    """Cancel queued runs and end the running worker processes now (not after their runs)."""
    procs = list(getattr(executor, "_processes", {}).values())
    executor.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        try:
            proc.terminate()
        except Exception:  # noqa: BLE001 - already gone
            pass
    for proc in procs:
        proc.join(timeout=2.0)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=2.0)
