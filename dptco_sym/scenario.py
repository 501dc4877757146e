"""Scenario files (TOML; every key in docs/scenario.md) parsed into frozen dataclasses.

Every key is checked: unknown keys, missing required keys and out-of-range
values raise :class:`~dptco_sym.errors.ScenarioError`, whose message names the
file, the key and what was expected.

Beyond the paper's example (all documented in docs/scenario.md):

* ``model.kind = "planar_arm"`` with ``n_links`` and a ``[model.links]`` table
  (``mass``, ``length``, ``com``, ``inertia``), the n-link planar arm of
  :mod:`dptco_sym.model`; ``theta`` may then be omitted (it is derived from the links).
* ``model.q_bounds = [[lo, hi], ...]`` for custom models whose mass matrix depends
  on a coordinate other than through periodic functions (Property 3 needs a box).
* ``[simulation]`` accepts ``rtol``, ``atol`` and ``closest`` (distance to T at
  which the scaled run stops, default 1e-9).

Limits (checked here, before anything is built; see :data:`LIMITS`): every number is
finite and representable as a float, and lies in a documented range (gains at most
1e30, positions and parameters at most 1e9 in magnitude, ...); ``n_agents`` at most
``MAX_AGENTS`` and at most ``MAX_EDGES`` edges, with a memory estimate in the message;
files of at most ``MAX_FILE_BYTES`` and nesting depth ``MAX_NESTING``; names are plain
ASCII identifiers; custom mass-matrix and Coriolis expressions are parsed here (whitelist
and limits of :mod:`dptco_sym.expr`) and evaluated at sample points of the coordinate and
parameter boxes, where each entry must be a finite real number; a custom mass matrix
that depends on a coordinate other than 2 pi-periodically needs ``q_bounds``.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ScenarioError
from .expr import ExpressionError, check_identifier

MAX_FILE_BYTES = 5_000_000   #: largest scenario file read
MAX_NESTING = 16             #: deepest nesting of arrays / tables in a scenario
MAX_AGENTS = 2000            #: largest network (dense Laplacian eigenvalues, one CasADi graph per agent)
MAX_EDGES = 200_000          #: most explicit or generated edges
MAX_DOF = 8                  #: most coordinates of a custom model
MAX_PARAMETERS = 64          #: most parameters of a custom model
BIG = 1e9                    #: magnitude limit of positions, parameters, bounds
GAIN_MAX = 1e30              #: magnitude limit of c, k1, k2, sigma (their products stay in float range)
LIMITS = {"file bytes": MAX_FILE_BYTES, "nesting": MAX_NESTING, "n_agents": MAX_AGENTS,
          "edges": MAX_EDGES, "coordinates": MAX_DOF, "parameters": MAX_PARAMETERS,
          "magnitude": BIG, "gains": GAIN_MAX, "iota": 100.0, "T": 1e6, "a": 1e6, "m": 20.0,
          "edge weight": 1e6, "s1, s2": 1e6}


def memory_estimate_bytes(n_agents: int, n_edges: int, n: int = 2, p: int = 3) -> float:
    """A rough up-front estimate of the memory a system of this size needs: the dense
    Laplacian and its eigen-decomposition (about 5 N^2 doubles), the edge list, and per agent
    the symbolic closed loop and the integrator's sparse Jacobian (measured at about 0.5 MB per
    agent for the two-link arm, scaled by (n + p)^2 / 25)."""
    return 8.0 * 5 * n_agents**2 + 100.0 * n_edges + 0.5e6 * n_agents * ((n + p) ** 2 / 25)


def _fmt_bytes(b: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= scale:
            return f"{b / scale:.3g} {unit}"
    return f"{b / 1e3:.3g} kB"

GRAPH_KINDS = ("cycle", "path", "star", "complete")
MODEL_KINDS = ("two_link", "custom", "planar_arm")
SCHEDULE_KINDS = ("reciprocal", "power", "exp")
FORMATIONS = ("hexagon", "polygon", "none")
OBJECTIVE_KINDS = ("source_seeking", "robust_source_seeking")

Vec = tuple[float, ...]
Rows = tuple[Vec, ...]


@dataclass(frozen=True)
class NetworkSpec:
    """Communication graph: a named family or explicit weighted edges (Assumption 1)."""

    n_agents: int
    graph: str | None
    edges: tuple[tuple[int, int, float], ...]


@dataclass(frozen=True)
class LinksSpec:
    """Physical link data of a planar arm: one entry per link."""

    mass: Vec
    length: Vec
    com: Vec
    inertia: Vec


@dataclass(frozen=True)
class ModelSpec:
    """The robot model. ``theta`` and ``theta_bounds`` hold one row per agent."""

    kind: str
    n: int
    p: int
    theta: Rows
    theta_bounds: tuple[tuple[tuple[float, float], ...], ...]
    coordinates: tuple[str, ...] = ()
    parameters: tuple[str, ...] = ()
    mass_matrix: tuple[tuple[str, ...], ...] = ()
    coriolis: tuple[tuple[str, ...], ...] | None = None
    q_bounds: tuple[tuple[float, float], ...] | None = None
    n_links: int = 0
    links: LinksSpec | None = None


@dataclass(frozen=True)
class ObjectiveSpec:
    """Source seeking (eq:opti_problem-1) in ybar = y - omega (robust kind: objective.py checks width)."""

    kind: str
    source: Vec
    s1: Vec
    s2: Vec
    formation: str
    offsets: Rows
    width: float | None = None


@dataclass(frozen=True)
class ScheduleSpec:
    """A class K_T gain mu(t) (Definition 1)."""

    kind: str
    T: float
    t0: float = 0.0
    a: float = 10.0
    m: float = 1.0


@dataclass(frozen=True)
class GainSpec:
    """The design parameters eta (eq:eta); k1, k2, sigma one entry per agent."""

    c: float
    iota: float
    k1: Vec
    k2: Vec
    sigma: Vec


@dataclass(frozen=True)
class InitialSpec:
    """Initial state; ``varpi`` defaults to y - offsets (zero initial tracking error)."""

    y: Rows
    qdot: Rows
    v: Rows
    theta_hat: Rows
    varpi: Rows


@dataclass(frozen=True)
class SimulationSpec:
    """Horizon and integrator tolerances."""

    t_end: float
    rtol: float = 1e-10
    atol: float = 1e-12
    closest: float = 1e-9


@dataclass(frozen=True)
class Scenario:
    """One networked system, as read from one TOML file."""

    name: str
    path: str
    network: NetworkSpec
    model: ModelSpec
    objective: ObjectiveSpec
    schedule: ScheduleSpec
    gains: GainSpec
    initial: InitialSpec
    simulation: SimulationSpec
    raw: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def n_agents(self) -> int:
        return self.network.n_agents


# ---------------------------------------------------------------------------
# reading helpers
# ---------------------------------------------------------------------------
class _Table:
    """A TOML table with the file name and key path for error messages."""

    def __init__(self, file: str, prefix: str, data: Any, allowed: tuple[str, ...]):
        if not isinstance(data, dict):
            raise ScenarioError(file, prefix or "<root>", "a table", data)
        self.file, self.prefix, self.data = file, prefix, data
        for key in data:
            if key not in allowed:
                raise ScenarioError(
                    file, self.key(key), f"one of the known keys ({', '.join(allowed)}); unknown key"
                )

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def has(self, name: str) -> bool:
        return name in self.data

    def err(self, name: str, expected: str, got: object = None) -> ScenarioError:
        return ScenarioError(self.file, self.key(name), expected, got)

    def get(self, name: str, default: Any = ...):
        if name in self.data:
            return self.data[name]
        if default is ...:
            raise ScenarioError(self.file, self.key(name), "this required key; it is missing")
        return default

    def sub(self, name: str, allowed: tuple[str, ...], required: bool = True) -> _Table:
        if name not in self.data and not required:
            return _Table(self.file, self.key(name), {}, allowed)
        return _Table(self.file, self.key(name), self.get(name), allowed)

    # scalar readers -----------------------------------------------------
    def number(self, name: str, default: Any = ..., *, lo: float | None = None,
               lo_open: bool = False, hi: float | None = BIG, hi_open: bool = False) -> float:
        value = self.get(name, default)
        return _check_number(value, self, name, lo=lo, lo_open=lo_open, hi=hi, hi_open=hi_open)

    def integer(self, name: str, default: Any = ..., *, lo: int | None = None,
                hi: int | None = None) -> int:
        value = self.get(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.err(name, "an integer", value)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise self.err(name, f"an integer in [{lo}, {hi if hi is not None else 'inf'}]", value)
        return value

    def choice(self, name: str, options: tuple[str, ...], default: Any = ...) -> str:
        value = self.get(name, default)
        if value not in options:
            raise self.err(name, f"one of {', '.join(repr(o) for o in options)}", value)
        return value

    def string(self, name: str, default: Any = ...) -> str:
        value = self.get(name, default)
        if not isinstance(value, str) or not value:
            raise self.err(name, "a non-empty string", value)
        return value


def _check_number(value, table: _Table, name: str, *, lo=None, lo_open=False, hi=BIG,
                  hi_open=False) -> float:
    """A finite float in [lo, hi] (open ends as told); ``hi`` defaults to BIG, and a value below
    -BIG is refused too unless ``lo`` says otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise table.err(name, "a number", value)
    if isinstance(value, int) and abs(value) > 2**1023:
        digits = len(str(abs(value))) if abs(value) < 10**4000 else "more than 4000"
        raise table.err(name, f"a number within float range (|x| < 1.8e308); an integer of {digits} "
                        "digits was given")
    value = float(value)
    if not math.isfinite(value):
        raise table.err(name, "a finite number", value)
    if lo is None and hi is not None and value < -hi:
        raise table.err(name, f"a number in [{-hi:g}, {hi:g}]", value)
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise table.err(name, f"a number {'>' if lo_open else '>='} {lo:g}", value)
    if hi is not None and (value > hi or (hi_open and value == hi)):
        raise table.err(name, f"a number {'<' if hi_open else '<='} {hi:g}", value)
    return value


def _vector(value, table: _Table, name: str, length: int, *, lo=None, lo_open=False, hi=BIG) -> Vec:
    if not isinstance(value, list) or len(value) != length:
        raise table.err(name, f"a list of {length} numbers", value)
    out = []
    for k, item in enumerate(value):
        out.append(_check_number(item, table, f"{name}[{k}]", lo=lo, lo_open=lo_open, hi=hi))
    return tuple(out)


def _per_agent_scalar(table: _Table, name: str, n_agents: int, *, lo=None, lo_open=False,
                      default: Any = ..., hi=BIG) -> Vec:
    """A scalar (broadcast to all agents) or a list of one value per agent."""
    value = table.get(name, default)
    if isinstance(value, list):
        return _vector(value, table, name, n_agents, lo=lo, lo_open=lo_open, hi=hi)
    return (_check_number(value, table, name, lo=lo, lo_open=lo_open, hi=hi),) * n_agents


def _per_agent_vector(table: _Table, name: str, n_agents: int, length: int,
                      default: Any = ..., allow_scalar: bool = False) -> Rows:
    """A vector shared by all agents, or one row per agent (``allow_scalar``: a number too)."""
    value = table.get(name, default)
    if allow_scalar and isinstance(value, (int, float)) and not isinstance(value, bool):
        x = _check_number(value, table, name)
        return ((x,) * length,) * n_agents
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        if len(value) != n_agents:
            raise table.err(name, f"{n_agents} rows (one per agent) of {length} numbers", value)
        return tuple(_vector(r, table, f"{name}[{i}]", length) for i, r in enumerate(value))
    row = _vector(value, table, name, length)
    return (row,) * n_agents


def _boxes(table: _Table, name: str, n_agents: int, p: int):
    value = table.get(name)

    def one_box(v, key):
        if not isinstance(v, list) or len(v) != p:
            raise table.err(key, f"a list of {p} [lower, upper] pairs", v)
        box = []
        for k, pair in enumerate(v):
            pk = f"{key}[{k}]"
            if not isinstance(pair, list) or len(pair) != 2:
                raise table.err(pk, "a [lower, upper] pair", pair)
            lo = _check_number(pair[0], table, pk + "[0]")
            hi = _check_number(pair[1], table, pk + "[1]")
            if lo > hi:
                raise table.err(pk, "lower <= upper", pair)
            box.append((lo, hi))
        return tuple(box)

    if isinstance(value, list) and value and isinstance(value[0], list) and value[0] \
            and isinstance(value[0][0], list):
        if len(value) != n_agents:
            raise table.err(name, f"{n_agents} boxes (one per agent)", value)
        return tuple(one_box(v, f"{name}[{i}]") for i, v in enumerate(value))
    box = one_box(value, name)
    return (box,) * n_agents


def _string_matrix(table: _Table, name: str, n: int, required: bool = True):
    value = table.get(name, ... if required else None)
    if value is None:
        return None
    if not isinstance(value, list) or len(value) != n or not all(
        isinstance(r, list) and len(r) == n for r in value
    ):
        raise table.err(name, f"a square {n}x{n} list of expressions (one row per coordinate)", value)
    for i, row in enumerate(value):
        for j, item in enumerate(row):
            if isinstance(item, bool) or not isinstance(item, (str, int, float)):
                raise table.err(f"{name}[{i}][{j}]", "an expression string or a number", item)
    return tuple(tuple(str(x) for x in row) for row in value)


def _names(table: _Table, name: str, limit: int) -> tuple[str, ...]:
    value = table.get(name)
    if not isinstance(value, list) or not value:
        raise table.err(name, "a non-empty list of identifier names", value)
    if len(value) > limit:
        raise table.err(name, f"at most {limit} names (the supported size)", len(value))
    for k, x in enumerate(value):
        why = check_identifier(x)
        if why:
            raise table.err(f"{name}[{k}]", why, x)
    if len(set(value)) != len(value):
        raise table.err(name, "distinct names", value)
    return tuple(value)


# ---------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------
def _network(root: _Table) -> NetworkSpec:
    t = root.sub("network", ("n_agents", "graph", "edges"))
    n_agents = t.integer("n_agents", lo=2)
    if n_agents > MAX_AGENTS:
        raise t.err("n_agents", f"at most {MAX_AGENTS} agents (the supported limit; about "
                    f"{_fmt_bytes(memory_estimate_bytes(n_agents, n_agents))} of memory would be needed "
                    f"for this network)", n_agents)
    if t.has("graph") and t.has("edges"):
        raise t.err("graph", "either 'graph' or 'edges', not both")
    if not t.has("graph") and not t.has("edges"):
        raise t.err("graph", "either 'graph' (cycle|path|star|complete) or 'edges'; both are missing")
    if t.has("graph"):
        kind = t.choice("graph", GRAPH_KINDS)
        if kind == "cycle" and n_agents < 3:
            raise t.err("graph", "at least 3 agents for a cycle", n_agents)
        n_edges = n_agents * (n_agents - 1) // 2 if kind == "complete" else n_agents
        if n_edges > MAX_EDGES:
            raise t.err("graph", f"at most {MAX_EDGES} edges (the supported limit); {kind!r} on "
                        f"{n_agents} agents has {n_edges} (about "
                        f"{_fmt_bytes(memory_estimate_bytes(n_agents, n_edges))} of memory)", kind)
        return NetworkSpec(n_agents, kind, ())
    raw = t.get("edges")
    if not isinstance(raw, list) or not raw:
        raise t.err("edges", "a non-empty list of [i, j, weight] triples", raw)
    if len(raw) > min(MAX_EDGES, n_agents * (n_agents - 1) // 2):
        raise t.err("edges", f"at most {min(MAX_EDGES, n_agents * (n_agents - 1) // 2)} edges "
                    f"(each undirected pair once, at most {MAX_EDGES})", f"{len(raw)} edges")
    edges = []
    seen = set()
    for k, e in enumerate(raw):
        key = f"edges[{k}]"
        if not isinstance(e, list) or len(e) != 3:
            raise t.err(key, "an [i, j, weight] triple", e)
        i, j, w = e
        for idx, val in (("0", i), ("1", j)):
            if isinstance(val, bool) or not isinstance(val, int) or not 0 <= val < n_agents:
                raise t.err(f"{key}[{idx}]", f"an agent index in 0..{n_agents - 1}", val)
        if i == j:
            raise t.err(key, "two different agents (self edges are not allowed)", e)
        w = _check_number(w, t, f"{key}[2]", lo=0.0, lo_open=True, hi=LIMITS["edge weight"])
        pair = (min(i, j), max(i, j))
        if pair in seen:
            raise t.err(key, "each undirected edge listed once", e)
        seen.add(pair)
        edges.append((i, j, w))
    return NetworkSpec(n_agents, None, tuple(edges))


def _links(t: _Table, n_links: int) -> LinksSpec | None:
    if not t.has("links"):
        return None
    lt = t.sub("links", ("mass", "length", "com", "inertia"))
    mass = _vector(lt.get("mass"), lt, "mass", n_links, lo=0.0, lo_open=True, hi=1e6)
    length = _vector(lt.get("length"), lt, "length", n_links, lo=0.0, lo_open=True, hi=1e3)
    com = _vector(lt.get("com"), lt, "com", n_links, lo=0.0, hi=1e3)
    inertia = _vector(lt.get("inertia"), lt, "inertia", n_links, lo=0.0, hi=1e6)
    return LinksSpec(mass, length, com, inertia)


def _model(root: _Table, n_agents: int) -> ModelSpec:  # noqa: C901 - to be split (complexity above 15)
    t = root.sub(
        "model",
        ("kind", "theta", "theta_bounds", "coordinates", "parameters", "mass_matrix",
         "coriolis", "q_bounds", "n_links", "links"),
    )
    kind = t.choice("kind", MODEL_KINDS)
    extra: dict[str, Any] = {}
    if kind == "two_link":
        for k in ("coordinates", "parameters", "mass_matrix", "coriolis", "n_links", "links"):
            if t.has(k):
                raise t.err(k, f"no '{k}' for kind 'two_link' (only for custom/planar_arm)")
        n, p = 2, 3
    elif kind == "planar_arm":
        for k in ("coordinates", "parameters", "mass_matrix", "coriolis"):
            if t.has(k):
                raise t.err(k, f"no '{k}' for kind 'planar_arm'")
        n_links = t.integer("n_links", lo=2, hi=4)
        n, p = n_links, 2 * n_links - 1
        extra["n_links"] = n_links
        extra["links"] = _links(t, n_links)
    else:
        for k in ("n_links", "links"):
            if t.has(k):
                raise t.err(k, f"no '{k}' for kind 'custom' (only for planar_arm)")
        coords = _names(t, "coordinates", MAX_DOF)
        params = _names(t, "parameters", MAX_PARAMETERS)
        clash = set(coords) & set(params)
        if clash:
            raise t.err("parameters", "names distinct from the coordinates", sorted(clash))
        velocities = {f"{c}_dot" for c in coords}
        clash = velocities & set(params)
        if clash:
            raise t.err("parameters", "names distinct from the velocities <coordinate>_dot", sorted(clash))
        n, p = len(coords), len(params)
        extra.update(
            coordinates=coords,
            parameters=params,
            mass_matrix=_string_matrix(t, "mass_matrix", n),
            coriolis=_string_matrix(t, "coriolis", n, required=False),
        )
    if t.has("q_bounds"):
        raw = t.get("q_bounds")
        if not isinstance(raw, list) or len(raw) != n:
            raise t.err("q_bounds", f"{n} [lower, upper] pairs (one per coordinate)", raw)
        qb = []
        for k, pair in enumerate(raw):
            if not isinstance(pair, list) or len(pair) != 2:
                raise t.err(f"q_bounds[{k}]", "a [lower, upper] pair", pair)
            lo = _check_number(pair[0], t, f"q_bounds[{k}][0]")
            hi = _check_number(pair[1], t, f"q_bounds[{k}][1]")
            if lo > hi:
                raise t.err(f"q_bounds[{k}]", "lower <= upper", pair)
            qb.append((lo, hi))
        extra["q_bounds"] = tuple(qb)
    if kind == "planar_arm" and not t.has("theta"):
        if extra["links"] is None:
            raise t.err("theta", "'theta' (base parameters) or a [model.links] table")
        theta = None
    else:
        theta = _per_agent_vector(t, "theta", n_agents, p)
    bounds = _boxes(t, "theta_bounds", n_agents, p)
    spec = ModelSpec(kind=kind, n=n, p=p, theta=theta, theta_bounds=bounds, **extra)
    if kind == "custom":
        _check_custom_expressions(t, spec)
    return spec


def _check_custom_expressions(t: _Table, spec: ModelSpec, samples: int = 64) -> None:  # noqa: C901 - to be split (complexity above 15)
    """Parse the custom mass matrix (and Coriolis matrix) with the whitelist, evaluate every
    entry at sample points of the coordinate box times the parameter boxes (corners and random
    points) and refuse an entry that is not a finite real number there; without q_bounds,
    refuse a mass matrix that is not 2 pi-periodic in every coordinate it depends on."""
    import numpy as np
    import sympy as sp

    from .expr import check_finite_real, parse_expression, symbols_vector

    q = symbols_vector(spec.coordinates)
    th = symbols_vector(spec.parameters)
    qd = symbols_vector([f"{c}_dot" for c in spec.coordinates])
    table = {s.name: s for s in q + th}
    M = []
    for i, row in enumerate(spec.mass_matrix):
        for j, text in enumerate(row):
            try:
                M.append(((i, j), parse_expression(text, table)))
            except ExpressionError as exc:
                raise t.err(f"mass_matrix[{i}][{j}]", f"an expression over the coordinates and "
                            f"parameters ({exc})") from None
    C = []
    if spec.coriolis is not None:
        ctable = dict(table, **{s.name: s for s in qd})
        for i, row in enumerate(spec.coriolis):
            for j, text in enumerate(row):
                try:
                    C.append(((i, j), parse_expression(text, ctable)))
                except ExpressionError as exc:
                    raise t.err(f"coriolis[{i}][{j}]", "an expression over the coordinates, "
                                f"<coordinate>_dot velocities and parameters ({exc})") from None
    rng = np.random.default_rng(12345)
    box_q = spec.q_bounds or ((-math.pi, math.pi),) * spec.n
    n_pts = samples
    vals: dict = {}
    for k, s in enumerate(q):
        lo, hi = box_q[k]
        vals[s] = np.concatenate([[lo, hi, 0.5 * (lo + hi)], rng.uniform(lo, hi, n_pts - 3)])
    # parameters: every agent's box, at its corners (two per axis, cycled) and inside
    boxes = set(spec.theta_bounds)
    cols = {s: [] for s in th}
    for box in boxes:
        for k, s in enumerate(th):
            lo, hi = box[k]
            corner = np.where(np.arange(n_pts) % (2 << (k % 16)) < (1 << (k % 16)), lo, hi)
            cols[s].append(np.where(np.arange(n_pts) < n_pts // 2, corner, rng.uniform(lo, hi, n_pts)))
    reps = len(boxes)
    for s in q:
        vals[s] = np.tile(vals[s], reps)
    for s in th:
        vals[s] = np.concatenate(cols[s])
    for s in qd:
        vals[s] = rng.uniform(-2.0, 2.0, n_pts * reps)
    for key, entries in (("mass_matrix", M), ("coriolis", C)):
        for (i, j), e in entries:
            ok, where = check_finite_real(e, {s: vals[s] for s in e.free_symbols} or {q[0]: vals[q[0]]})
            if not ok:
                at = ", ".join(f"{k} = {v:.6g}" for k, v in sorted(where.items()))
                raise t.err(f"{key}[{i}][{j}]", "an expression that is a finite real number over the "
                            "coordinate box (q_bounds, else [-pi, pi]) and theta_bounds",
                            f"{spec.__getattribute__(key)[i][j]} at {at}")
    if spec.q_bounds is None:
        shift = {s: vals[s] + 2 * math.pi for s in q}
        for (i, j), e in M:
            for s in q:
                if s not in e.free_symbols:
                    continue
                base = {x: vals[x] for x in e.free_symbols}
                a = np.broadcast_to(_eval(e, base), (n_pts * reps,))
                b = np.broadcast_to(_eval(e, {**base, s: shift[s]}), (n_pts * reps,))
                if not np.allclose(a, b, rtol=1e-9, atol=1e-9 * max(1.0, float(np.max(np.abs(a))))):
                    raise t.err("q_bounds", f"a box for the coordinates: mass_matrix[{i}][{j}] depends on "
                                f"{s.name} other than 2 pi-periodically, so Property 3 (k_mlow I <= M(q) "
                                "<= k_mbar I) needs q_bounds = [[lower, upper], ...]; it is missing")
    del sp


def _eval(e, values):
    from .expr import evaluate

    return evaluate(e, values)


def regular_polygon(n_agents: int) -> Rows:
    """Unit regular N-gon offsets, agent 0 at angle 0 (the paper's hexagon for N = 6)."""
    return tuple(
        (math.cos(2 * math.pi * i / n_agents), math.sin(2 * math.pi * i / n_agents))
        for i in range(n_agents)
    )


def _objective(root: _Table, n_agents: int, n: int) -> ObjectiveSpec:
    t = root.sub("objective", ("kind", "source", "s1", "s2", "formation", "offsets", "width"))
    kind = t.choice("kind", OBJECTIVE_KINDS)
    width = t.number("width", lo=0.0, lo_open=True, hi=BIG) if t.has("width") else None
    source = _vector(t.get("source"), t, "source", n)
    s1 = _per_agent_scalar(t, "s1", n_agents, lo=0.0, hi=LIMITS["s1, s2"])
    s2 = _per_agent_scalar(t, "s2", n_agents, lo=0.0, hi=LIMITS["s1, s2"])
    for i in range(n_agents):
        if s1[i] + s2[i] <= 0:
            raise t.err("s1", "s1 + s2 > 0 for every agent (Assumption 3: strong convexity); "
                        f"agent {i} has s1 + s2 = {s1[i] + s2[i]:g}")
    if t.has("formation") and t.has("offsets"):
        raise t.err("formation", "either 'formation' or 'offsets', not both")
    if t.has("offsets"):
        offsets = _per_agent_vector(t, "offsets", n_agents, n)
        formation = "custom"
    else:
        formation = t.choice("formation", FORMATIONS, "none")
        if formation == "none":
            offsets = ((0.0,) * n,) * n_agents
        else:
            if n != 2:
                raise t.err("formation", f"a planar model (n = 2) for formation {formation!r}", n)
            if formation == "hexagon" and n_agents != 6:
                raise t.err("formation", "6 agents for 'hexagon' (use 'polygon' for other N)", n_agents)
            offsets = regular_polygon(n_agents)
    return ObjectiveSpec(kind, source, s1, s2, formation, offsets, width)


def _schedule(root: _Table) -> ScheduleSpec:
    t = root.sub("schedule", ("kind", "a", "m", "T", "t0"))
    kind = t.choice("kind", SCHEDULE_KINDS)
    T = t.number("T", lo=0.0, lo_open=True, hi=LIMITS["T"])
    t0 = t.number("t0", 0.0, hi=1e6)
    if kind != "reciprocal" and t.has("a"):
        raise t.err("a", "'a' only with kind = 'reciprocal'")
    if kind != "power" and t.has("m"):
        raise t.err("m", "'m' only with kind = 'power'")
    a = t.number("a", lo=0.0, lo_open=True, hi=LIMITS["a"]) if kind == "reciprocal" else 10.0
    m = t.number("m", lo=1.0, hi=LIMITS["m"]) if kind == "power" else 1.0
    return ScheduleSpec(kind, T, t0, a, m)


def _gains(root: _Table, n_agents: int) -> GainSpec:
    t = root.sub("gains", ("c", "iota", "k1", "k2", "sigma"))
    return GainSpec(
        c=t.number("c", lo=0.0, lo_open=True, hi=GAIN_MAX),
        iota=t.number("iota", lo=0.0, lo_open=True, hi=LIMITS["iota"]),
        k1=_per_agent_scalar(t, "k1", n_agents, lo=0.0, lo_open=True, hi=GAIN_MAX),
        k2=_per_agent_scalar(t, "k2", n_agents, lo=0.0, lo_open=True, hi=GAIN_MAX),
        sigma=_per_agent_scalar(t, "sigma", n_agents, lo=0.0, lo_open=True, hi=GAIN_MAX),
    )


def _initial(root: _Table, n_agents: int, n: int, p: int, offsets: Rows) -> InitialSpec:
    t = root.sub("initial", ("y", "qdot", "v", "theta_hat", "varpi"))
    y = _per_agent_vector(t, "y", n_agents, n)
    qdot = _per_agent_vector(t, "qdot", n_agents, n, default=0.0, allow_scalar=True)
    v = _per_agent_vector(t, "v", n_agents, n, default=0.0, allow_scalar=True)
    for k in range(n):
        total = sum(v[i][k] for i in range(n_agents))
        if abs(total) > 1e-12 * max(1.0, sum(abs(v[i][k]) for i in range(n_agents))):
            raise t.err("v", f"initial v summing to zero over agents (Proposition 1); component {k} sums to {total:g}")
    theta_hat = _per_agent_vector(t, "theta_hat", n_agents, p, allow_scalar=True)
    default_varpi = tuple(
        tuple(y[i][k] - offsets[i][k] for k in range(n)) for i in range(n_agents)
    )
    varpi = _per_agent_vector(t, "varpi", n_agents, n, default=[list(r) for r in default_varpi])
    return InitialSpec(y, qdot, v, theta_hat, varpi)


def _simulation(root: _Table, schedule: ScheduleSpec) -> SimulationSpec:
    t = root.sub("simulation", ("t_end", "rtol", "atol", "closest"))
    T_end = schedule.T + schedule.t0
    t_end = t.number("t_end", lo=T_end, hi=T_end + 1e6)
    # the last pre-T point T + t0 - closest must stay strictly before T + t0 in floating point,
    # with room for the integrator's relative error in the remaining time
    c_lo = closest_lower_bound(T_end)
    if t.has("closest"):
        c = t.number("closest", lo=0.0, lo_open=True, hi=schedule.T, hi_open=True)
        if c < c_lo:
            raise t.err("closest", f"a distance to T of at least {c_lo:.3g} (64 units in the last place of "
                        f"T + t0 = {T_end:g}: a smaller one puts the last pre-T point at T itself in floating "
                        "point)", c)
    return SimulationSpec(
        t_end=t_end,
        rtol=t.number("rtol", 1e-10, lo=1e-15, hi=1e-2),
        atol=t.number("atol", 1e-12, lo=1e-300, hi=1.0),
        closest=t.number("closest", 1e-9, lo=c_lo, hi=schedule.T, hi_open=True),
    )


def closest_lower_bound(T_end: float) -> float:
    """Smallest distance to T accepted for a stop: 64 units in the last place of T + t0 (and at
    least 1e-300), so that T + t0 - distance is a float strictly before T + t0 even after the
    integrator's relative error in the remaining time."""
    return max(64 * math.ulp(abs(T_end)), 1e-300)


def parse_scenario(data: dict, file: str = "<scenario>") -> Scenario:
    """Validate a decoded TOML document (the format of docs/scenario.md)."""
    _check_nesting(data, file)
    try:
        return _parse(data, file)
    except RecursionError:
        raise ScenarioError(file, "<root>", f"a document nested at most {MAX_NESTING} levels deep") from None


def _check_nesting(data, file: str) -> None:
    """Refuse documents nested deeper than MAX_NESTING (checked without recursion)."""
    stack = [(data, 0, "<root>")]
    while stack:
        obj, depth, where = stack.pop()
        if depth > MAX_NESTING:
            raise ScenarioError(file, where, f"arrays and tables nested at most {MAX_NESTING} levels deep")
        if isinstance(obj, dict):
            stack.extend((v, depth + 1, f"{k}" if where == "<root>" else f"{where}.{k}")
                         for k, v in obj.items())
        elif isinstance(obj, list):
            stack.extend((v, depth + 1, where) for v in obj[:MAX_EDGES + 1])


def _parse(data: dict, file: str) -> Scenario:
    root = _Table(file, "", data, ("name", "network", "model", "objective", "schedule", "gains",
                                   "initial", "simulation"))
    name = root.string("name")
    if len(name) > 200 or not name.isprintable():
        raise root.err("name", "a printable one-line name of at most 200 characters", name)
    network = _network(root)
    model = _model(root, network.n_agents)
    objective = _objective(root, network.n_agents, model.n)
    schedule = _schedule(root)
    gains = _gains(root, network.n_agents)
    initial = _initial(root, network.n_agents, model.n, model.p, objective.offsets)
    simulation = _simulation(root, schedule)
    return Scenario(name, file, network, model, objective, schedule, gains, initial, simulation,
                    raw=data)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; bad files raise ScenarioError."""
    path = Path(path)
    try:
        if path.is_dir():
            raise ScenarioError(str(path), "<file>", "a scenario file; this is a directory")
        if path.exists() and not path.is_file():   # /dev/zero, a FIFO: never read without end
            raise ScenarioError(str(path), "<file>", "a regular scenario file (not a device or pipe)")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
        if len(raw) > MAX_FILE_BYTES:
            raise ScenarioError(str(path), "<file>", f"a scenario file of at most {MAX_FILE_BYTES} bytes",
                                f"{path.stat().st_size} bytes")
        text = raw.decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(str(path), "<file>", "an existing scenario file; not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "<file>", f"a readable UTF-8 file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), "<file>", f"valid TOML ({exc})") from None
    except RecursionError:
        raise ScenarioError(str(path), "<file>", f"TOML nested at most {MAX_NESTING} levels deep "
                            "(arrays or inline tables nest too deeply to read)") from None
    except (ValueError, MemoryError) as exc:   # e.g. an integer literal beyond Python's digit limit
        raise ScenarioError(str(path), "<file>", f"valid TOML ({type(exc).__name__}: {str(exc)[:160]})") from None
    return parse_scenario(data, str(path))


def builtin_scenario_path() -> Path:
    """The paper's six-robot scenario shipped with the package."""
    return Path(__file__).with_name("data") / "paper.toml"
