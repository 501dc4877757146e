"""Scenario files (TOML, CONTRACT.md section 1) parsed into frozen dataclasses.

Every key is checked: unknown keys, missing required keys and out-of-range
values raise :class:`~dptco_sym.errors.ScenarioError`, whose message names the
file, the key and what was expected.

Extensions beyond CONTRACT.md (documented in the README):

* ``model.kind = "planar_arm"`` with ``n_links`` and a ``[model.links]`` table
  (``mass``, ``length``, ``com``, ``inertia``), the n-link planar arm of
  :mod:`dptco_sym.model`; ``theta`` may then be omitted (it is derived from the links).
* ``model.q_bounds = [[lo, hi], ...]`` for custom models whose mass matrix depends
  on a coordinate other than through periodic functions (Property 3 needs a box).
* ``[simulation]`` accepts ``rtol``, ``atol`` and ``closest`` (distance to T at
  which the scaled run stops, default 1e-9).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ScenarioError

GRAPH_KINDS = ("cycle", "path", "star", "complete")
MODEL_KINDS = ("two_link", "custom", "planar_arm")
SCHEDULE_KINDS = ("reciprocal", "power", "exp")
FORMATIONS = ("hexagon", "polygon", "none")
OBJECTIVE_KINDS = ("source_seeking",)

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
    """Source seeking (eq:opti_problem-1) in the optimisation coordinates ybar = y - omega."""

    kind: str
    source: Vec
    s1: Vec
    s2: Vec
    formation: str
    offsets: Rows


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

    def sub(self, name: str, allowed: tuple[str, ...], required: bool = True) -> "_Table":
        if name not in self.data and not required:
            return _Table(self.file, self.key(name), {}, allowed)
        return _Table(self.file, self.key(name), self.get(name), allowed)

    # scalar readers -----------------------------------------------------
    def number(self, name: str, default: Any = ..., *, lo: float | None = None,
               lo_open: bool = False, hi: float | None = None) -> float:
        value = self.get(name, default)
        return _check_number(value, self, name, lo=lo, lo_open=lo_open, hi=hi)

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


def _check_number(value, table: _Table, name: str, *, lo=None, lo_open=False, hi=None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise table.err(name, "a number", value)
    value = float(value)
    if not math.isfinite(value):
        raise table.err(name, "a finite number", value)
    if lo is not None and (value < lo or (lo_open and value == lo)):
        raise table.err(name, f"a number {'>' if lo_open else '>='} {lo:g}", value)
    if hi is not None and value > hi:
        raise table.err(name, f"a number <= {hi:g}", value)
    return value


def _vector(value, table: _Table, name: str, length: int, *, lo=None, lo_open=False) -> Vec:
    if not isinstance(value, list) or len(value) != length:
        raise table.err(name, f"a list of {length} numbers", value)
    out = []
    for k, item in enumerate(value):
        out.append(_check_number(item, table, f"{name}[{k}]", lo=lo, lo_open=lo_open))
    return tuple(out)


def _per_agent_scalar(table: _Table, name: str, n_agents: int, *, lo=None, lo_open=False,
                      default: Any = ...) -> Vec:
    """A scalar (broadcast to all agents) or a list of one value per agent."""
    value = table.get(name, default)
    if isinstance(value, list):
        return _vector(value, table, name, n_agents, lo=lo, lo_open=lo_open)
    return (_check_number(value, table, name, lo=lo, lo_open=lo_open),) * n_agents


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


def _names(table: _Table, name: str) -> tuple[str, ...]:
    value = table.get(name)
    if not isinstance(value, list) or not value or not all(
        isinstance(x, str) and x.isidentifier() for x in value
    ):
        raise table.err(name, "a non-empty list of identifier names", value)
    if len(set(value)) != len(value):
        raise table.err(name, "distinct names", value)
    return tuple(value)


# ---------------------------------------------------------------------------
# sections
# ---------------------------------------------------------------------------
def _network(root: _Table) -> NetworkSpec:
    t = root.sub("network", ("n_agents", "graph", "edges"))
    n_agents = t.integer("n_agents", lo=2)
    if t.has("graph") and t.has("edges"):
        raise t.err("graph", "either 'graph' or 'edges', not both")
    if not t.has("graph") and not t.has("edges"):
        raise t.err("graph", "either 'graph' (cycle|path|star|complete) or 'edges'; both are missing")
    if t.has("graph"):
        kind = t.choice("graph", GRAPH_KINDS)
        if kind == "cycle" and n_agents < 3:
            raise t.err("graph", "at least 3 agents for a cycle", n_agents)
        return NetworkSpec(n_agents, kind, ())
    raw = t.get("edges")
    if not isinstance(raw, list) or not raw:
        raise t.err("edges", "a non-empty list of [i, j, weight] triples", raw)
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
        w = _check_number(w, t, f"{key}[2]", lo=0.0, lo_open=True)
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
    mass = _vector(lt.get("mass"), lt, "mass", n_links, lo=0.0, lo_open=True)
    length = _vector(lt.get("length"), lt, "length", n_links, lo=0.0, lo_open=True)
    com = _vector(lt.get("com"), lt, "com", n_links, lo=0.0)
    inertia = _vector(lt.get("inertia"), lt, "inertia", n_links, lo=0.0)
    return LinksSpec(mass, length, com, inertia)


def _model(root: _Table, n_agents: int) -> ModelSpec:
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
        coords = _names(t, "coordinates")
        params = _names(t, "parameters")
        clash = set(coords) & set(params)
        if clash:
            raise t.err("parameters", "names distinct from the coordinates", sorted(clash))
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
    return ModelSpec(kind=kind, n=n, p=p, theta=theta, theta_bounds=bounds, **extra)


def regular_polygon(n_agents: int) -> Rows:
    """Unit regular N-gon offsets, agent 0 at angle 0 (the paper's hexagon for N = 6)."""
    return tuple(
        (math.cos(2 * math.pi * i / n_agents), math.sin(2 * math.pi * i / n_agents))
        for i in range(n_agents)
    )


def _objective(root: _Table, n_agents: int, n: int) -> ObjectiveSpec:
    t = root.sub("objective", ("kind", "source", "s1", "s2", "formation", "offsets"))
    kind = t.choice("kind", OBJECTIVE_KINDS)
    source = _vector(t.get("source"), t, "source", n)
    s1 = _per_agent_scalar(t, "s1", n_agents, lo=0.0)
    s2 = _per_agent_scalar(t, "s2", n_agents, lo=0.0)
    for i in range(n_agents):
        if s1[i] + s2[i] <= 0:
            raise t.err("s1", f"s1 + s2 > 0 for every agent (Assumption 3: strong convexity); agent {i} has s1 + s2 = {s1[i] + s2[i]:g}")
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
    return ObjectiveSpec(kind, source, s1, s2, formation, offsets)


def _schedule(root: _Table) -> ScheduleSpec:
    t = root.sub("schedule", ("kind", "a", "m", "T", "t0"))
    kind = t.choice("kind", SCHEDULE_KINDS)
    T = t.number("T", lo=0.0, lo_open=True)
    t0 = t.number("t0", 0.0)
    if kind != "reciprocal" and t.has("a"):
        raise t.err("a", "'a' only with kind = 'reciprocal'")
    if kind != "power" and t.has("m"):
        raise t.err("m", "'m' only with kind = 'power'")
    a = t.number("a", lo=0.0, lo_open=True) if kind == "reciprocal" else 10.0
    m = t.number("m", lo=1.0) if kind == "power" else 1.0
    return ScheduleSpec(kind, T, t0, a, m)


def _gains(root: _Table, n_agents: int) -> GainSpec:
    t = root.sub("gains", ("c", "iota", "k1", "k2", "sigma"))
    return GainSpec(
        c=t.number("c", lo=0.0, lo_open=True),
        iota=t.number("iota", lo=0.0, lo_open=True),
        k1=_per_agent_scalar(t, "k1", n_agents, lo=0.0, lo_open=True),
        k2=_per_agent_scalar(t, "k2", n_agents, lo=0.0, lo_open=True),
        sigma=_per_agent_scalar(t, "sigma", n_agents, lo=0.0, lo_open=True),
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
    t_end = t.number("t_end", lo=schedule.t0, lo_open=True)
    return SimulationSpec(
        t_end=t_end,
        rtol=t.number("rtol", 1e-10, lo=0.0, lo_open=True, hi=1e-2),
        atol=t.number("atol", 1e-12, lo=0.0, lo_open=True, hi=1.0),
        closest=t.number("closest", 1e-9, lo=0.0, lo_open=True, hi=schedule.T),
    )


def parse_scenario(data: dict, file: str = "<scenario>") -> Scenario:
    """Validate a decoded TOML document (see CONTRACT.md section 1)."""
    root = _Table(file, "", data, ("name", "network", "model", "objective", "schedule", "gains",
                                   "initial", "simulation"))
    name = root.string("name")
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
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(str(path), "<file>", "an existing scenario file; not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "<file>", f"a readable UTF-8 file ({exc})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(path), "<file>", f"valid TOML ({exc})") from None
    return parse_scenario(data, str(path))


def builtin_scenario_path() -> Path:
    """The paper's six-robot scenario shipped with the package."""
    return Path(__file__).with_name("data") / "paper.toml"
