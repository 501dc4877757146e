"""Cold and warm ``dptco regressor`` on the 4-link planar arm: the derivation cache's effect.

Runs the CLI in fresh processes with a temporary cache directory: first call (derives and
stores), then ``--repeat`` warm calls per format (load and check). Prints wall-clock and CPU
(user + sys of the child) seconds and whether every warm output equals the cold one.

Run: PYTHONPATH=$PWD python benchmarks/regressor_cache.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCENARIO = """name = "planar4-bench"
[network]
n_agents = 3
graph = "path"
[model]
kind = "planar_arm"
n_links = 4
theta_bounds = [[2.8959, 3.0141], [0.978775, 1.018725], [0.22295, 0.23205], [0.020825, 0.021675],
                [1.5435, 1.6065], [0.49, 0.51], [0.0735, 0.0765]]
[model.links]
mass = [2.0, 1.5, 1.0, 0.5]
length = [0.9, 0.7, 0.5, 0.3]
com = [0.45, 0.35, 0.25, 0.15]
inertia = [0.12, 0.08, 0.04, 0.01]
[objective]
kind = "source_seeking"
source = [0.5, 0.8, 0.1, 0.2]
s1 = 1.0
s2 = 0.5
[schedule]
kind = "reciprocal"
a = 10.0
T = 2.0
[gains]
c = 1.3
iota = 2.44
k1 = 5.0
k2 = 30.0
sigma = 4.0
[initial]
y = [[0.1, 0.6, 0.0, 0.0], [0.7, 1.0, 0.0, 0.0], [-0.3, 0.9, 0.0, 0.0]]
theta_hat = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
[simulation]
t_end = 3.0
"""


def run(path: Path, fmt: str, env: dict) -> tuple[float, float, str]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "dptco_sym.cli", "regressor", str(path), "--format", fmt],
                         capture_output=True, text=True, env=env)
    if res.returncode != 0:
        raise SystemExit(f"regressor --format {fmt} failed: {res.stderr.strip()}")
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, res.stdout


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "planar4.toml"
        path.write_text(SCENARIO)
        env = dict(os.environ, DPTCO_CACHE_DIR=str(Path(tmp) / "cache"))
        print(f"{platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
              f"load {os.getloadavg()[0]:.1f}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
        wall, cpu, cold = run(path, "json", env)
        print(f"cold json: {wall:.2f} s wall, {cpu:.2f} s CPU")
        ok = True
        for fmt in ("json", "latex", "c", "python", "casadi"):
            first = run(path, fmt, env)[2] if fmt != "json" else cold
            for _ in range(args.repeat):
                wall, cpu, out = run(path, fmt, env)
                ok &= out == first
                print(f"warm {fmt:7s}: {wall:.2f} s wall, {cpu:.2f} s CPU")
        print("warm outputs identical to the first:", ok)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
