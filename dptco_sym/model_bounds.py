"""Property 3 bounds ``k_mlow I <= M(q) <= k_mbar I`` and Property 2's ``rho`` over a parameter box.

The model layer (:mod:`dptco_sym.model`) derives M, C and Omega; this module bounds them
numerically over the parameter box ``theta_bounds`` and the coordinate box of q.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from .errors import ModelError
from .model import _RNG_SEED, ELModel


@dataclass(frozen=True)
class MassBounds:
    """Property 3 constants and the states that attain them."""

    k_m_low: float
    k_m_bar: float
    argmin: dict = field(default_factory=dict)
    argmax: dict = field(default_factory=dict)


@dataclass(frozen=True)
class RhoBound:
    """Property 2 constant rho = max(a, b), with a and b the sups of the degree-1 and
    degree-2 parts of ||Omega|| (spectral norm) over unit w."""

    rho: float
    linear_part: float
    quadratic_part: float


def mass_bounds(model: ELModel, theta_box) -> MassBounds:
    """Property 3 over a parameter box and the coordinate box.

    M is affine in theta, so lambda_max(M) is convex and lambda_min(M) concave in
    theta: their extremes over the box lie at its vertices (exact). Over q a dense
    grid plus random samples is refined by bounded local search (L-BFGS-B).
    """
    from scipy.optimize import minimize  # local refinement only

    box_q = model.coordinate_box()
    if box_q is None:
        raise ModelError(
            f"model {model.name}: M depends on a coordinate other than periodically and no "
            "model.q_bounds were given; Property 3 (k_mlow I <= M <= k_mbar I) needs a box")
    dep = [k for k, qk in enumerate(model.q) if qk in model.M.free_symbols]
    vertices = list(itertools.product(*[(lo, hi) if lo != hi else (lo,) for lo, hi in theta_box]))
    d = len(dep)
    rng = np.random.default_rng(_RNG_SEED)
    budget = max(2000, int(2e6 / max(1, len(vertices))))
    per_axis = (max(9, int(budget ** (1.0 / max(d, 1)))) | 1) if d else 1  # odd: contains 0
    if d:
        axes = [np.linspace(box_q[k][0], box_q[k][1], per_axis) for k in dep]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, d)
        rand = rng.uniform([box_q[k][0] for k in dep], [box_q[k][1] for k in dep], size=(2000, d))
        pts = np.vstack([grid, rand])
    else:
        pts = np.zeros((1, 0))
    Mfun = sp.lambdify([[model.q[k] for k in dep], model.theta], list(model.M), "numpy")

    def eig_at(qs: np.ndarray, th) -> np.ndarray:
        cols = [qs[:, j] for j in range(d)]
        raw = Mfun(cols, list(th))
        mats = np.empty((qs.shape[0], model.n, model.n))
        for i in range(model.n):
            for j in range(model.n):
                mats[:, i, j] = np.broadcast_to(np.asarray(raw[i * model.n + j], dtype=float),
                                                qs.shape[0])
        return np.linalg.eigvalsh(mats)

    best_lo, best_hi = (np.inf, None), (-np.inf, None)
    for th in vertices:
        ev = eig_at(pts, th)
        lo_vals, hi_vals = ev[:, 0], ev[:, -1]
        for sign, vals, which in ((1.0, lo_vals, "lo"), (-1.0, hi_vals, "hi")):
            order = np.argsort(sign * vals)[:3]
            for idx in order:
                x0 = pts[idx]
                if d:
                    res = minimize(lambda x: sign * eig_at(x[None, :], th)[0, 0 if which == "lo" else -1],
                                   x0, method="L-BFGS-B", bounds=[box_q[k] for k in dep])
                    val, xq = sign * float(res.fun), res.x
                    if sign * val > sign * vals[idx]:
                        val, xq = float(vals[idx]), x0
                else:
                    val, xq = float(vals[idx]), x0
                if which == "lo" and val < best_lo[0]:
                    best_lo = (val, (xq, th))
                if which == "hi" and val > best_hi[0]:
                    best_hi = (val, (xq, th))
    if best_lo[0] <= 0:
        raise ModelError(f"model {model.name}: M is not positive definite over the box "
                         f"(lambda_min = {best_lo[0]:.4g}); Property 3 fails")

    def where(arg):
        xq, th = arg
        return {"q": {model.q[k].name: float(xq[j]) for j, k in enumerate(dep)},
                "theta": [float(t) for t in th]}

    return MassBounds(float(best_lo[0]), float(best_hi[0]), where(best_lo[1]), where(best_hi[1]))


# --------------------------------------------------------------- Property 2 rho
def regressor_parts(model: ELModel) -> tuple[sp.Matrix, sp.Matrix]:
    """Split Omega into its degree-1 and degree-2 parts in w = [qdot; x1; x2]."""
    s = sp.Symbol("_scale")
    w = model.qdot + model.x1 + model.x2
    scaled = model.Omega.subs({x: s * x for x in w}, simultaneous=True).applyfunc(sp.expand)
    parts = []
    for deg in (1, 2):
        parts.append(scaled.applyfunc(lambda e: e.coeff(s, deg)))
    rest = (scaled - parts[0] * s - parts[1] * s**2).applyfunc(sp.expand)
    if any(e != 0 for e in rest):
        raise ModelError(f"model {model.name}: Omega is not of degree 1 and 2 in w = [qdot, x1, x2]; "
                         "the bound of Property 2 does not apply")
    return parts[0], parts[1]

def rho_bound(model: ELModel, samples: int = 20000) -> RhoBound:
    """rho of Property 2 (spectral norm): max of the sups of the two homogeneous parts
    over unit w; exact characterisation, evaluated by sampling and local refinement."""
    from scipy.optimize import minimize

    box_q = model.coordinate_box()
    if box_q is None:
        raise ModelError(f"model {model.name}: rho needs a coordinate box (model.q_bounds)")
    lin, quad = regressor_parts(model)
    w = model.qdot + model.x1 + model.x2
    rng = np.random.default_rng(_RNG_SEED)
    out = []
    for part in (lin, quad):
        f = sp.lambdify([model.q, w], part, "numpy")

        def norm_at(qv, wv, f=f):
            wv = wv / np.linalg.norm(wv)
            return float(np.linalg.norm(np.asarray(f(list(qv), list(wv)), dtype=float), 2))

        lo = np.array([b[0] for b in box_q])
        hi = np.array([b[1] for b in box_q])
        qs = rng.uniform(lo, hi, size=(samples, model.n))
        ws = rng.normal(size=(samples, len(w)))
        vals = np.array([norm_at(qs[k], ws[k]) for k in range(samples)])
        best = float(vals.max())
        for idx in np.argsort(-vals)[:5]:
            x0 = np.concatenate([qs[idx], ws[idx]])
            res = minimize(lambda x: -norm_at(np.clip(x[: model.n], lo, hi), x[model.n:]), x0,
                           method="Nelder-Mead", options={"maxiter": 4000, "xatol": 1e-10, "fatol": 1e-12})
            best = max(best, float(-res.fun))
        out.append(best)
    return RhoBound(max(out), out[0], out[1])
