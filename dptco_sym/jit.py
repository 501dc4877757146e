"""C code generation of CasADi functions, compiled once and cached by expression hash.

``compiled(f)`` generates C for ``f`` and its Jacobian (``jac_<name>``, which CasADi's
``external`` loader picks up for CVODES' Newton matrix), compiles it with the system C
compiler and loads it. The cache key is a SHA-256 of the serialised expression graph, the
CasADi version and the compiler flags, so an unchanged closed loop is compiled once.
Cache directory: ``$DPTCO_JIT_CACHE`` or ``~/.cache/dptco_sym/jit``.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from .errors import ComputationError

CFLAGS = ("-O2", "-shared", "-fPIC")


def cache_dir() -> Path:
    d = Path(os.environ.get("DPTCO_JIT_CACHE", Path.home() / ".cache" / "dptco_sym" / "jit"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def expression_hash(f: ca.Function) -> str:
    h = hashlib.sha256()
    h.update(f.serialize().encode())
    h.update(ca.__version__.encode())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()[:24]


def compiled(f: ca.Function, compiler: str | None = None, with_jacobian: bool = True) -> ca.Function:
    """``f`` as a compiled external function (with its Jacobian unless told otherwise), from the
    cache if present."""
    cc = compiler or os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise ComputationError("jit: no C compiler found (install gcc or set CC), or run without --jit")
    key = expression_hash(f) + ("" if with_jacobian else "_nojac")
    lib = cache_dir() / f"{f.name()}_{key}.so"
    if not lib.exists():
        with tempfile.TemporaryDirectory() as tmp:
            src = f"{f.name()}_{key}.c"
            cg = ca.CodeGenerator(src)
            cg.add(f)
            if with_jacobian:
                cg.add(f.jacobian())
            cg.generate(tmp + os.sep)
            tmp_lib = Path(tmp) / lib.name
            res = subprocess.run([cc, *CFLAGS, str(Path(tmp) / src), "-o", str(tmp_lib), "-lm"],
                                 capture_output=True, text=True)
            if res.returncode != 0:
                raise ComputationError(f"jit: compiling {src} failed: {res.stderr.strip()[:400]}")
            shutil.move(str(tmp_lib), lib)  # atomic within the cache directory's file system
    return ca.external(f.name(), str(lib))


def dae_function(name: str, x, p, ode, t=None) -> ca.Function:
    """A CasADi DAE Function with the integrator's standard signature (t, x, z, p, u) -> (ode, ...)."""
    t = t if t is not None else ca.SX.sym("t")
    empty = ca.SX(0, 1)
    return ca.Function(name, [t, x, ca.SX.sym("z", 0), p, ca.SX.sym("u", 0)], [ode, empty, empty, empty],
                       ca.dyn_in(), ca.dyn_out())
