"""Parameter sweeps: closed-loop runs over a grid of node parameters (``ftc sweep``).

A study is a grid (axes of parameter values, named as ``--set`` names them: ``NODE:NAME`` or
``NAME`` for every node whose table has it) times, optionally, ``N`` Monte Carlo plants per
point drawn inside :mod:`~ftc_control.core.tuning.montecarlo`'s ranges. Its runs are
numbered ``0 .. total-1``: run ``k`` is grid point ``k // N`` (the first axis varies slowest)
and plant ``j = k % N``, drawn from the generator seeded with ``(seed, j)`` exactly as
``ftc montecarlo --seed seed`` draws its run ``j``. So a run's result depends on its index
alone, not on where, when or in which batch it ran, and every point sees the same plants
(the comparison between points is paired).

A run that cannot be made or does not finish (a point whose set the constructors refuse,
M(q) not positive definite; ranges no plant satisfies; a NaN) is a row with ``status``
``failed`` and its reason, never an exception. Values that a parameter's table row refuses
(type, range, length) are refused when the grid is parsed, before any run.

Nothing here starts processes or holds state: :meth:`Study.run` takes a cache the caller
owns (the engine, ``ftc_control/cluster/``, keeps one per worker).
"""
from __future__ import annotations

import difflib
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, MutableMapping, Sequence

import numpy as np
import yaml

from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.core.simulation.metrics import compute_metrics
from ftc_control.core.simulation.scenario import (NODES, TABLES, ScenarioFile,
                                                  scenario_from_values)
from ftc_control.core.tuning import montecarlo as mc
from ftc_control.errors import FtcError, FtcParameterError

#: Per-joint metrics of metrics.json, in the order of runs.csv's columns.
METRICS = ("rms_tracking_error_rad", "max_tracking_error_rad", "settling_time_s",
           "rms_velocity_error_rad_s", "peak_torque_nm", "torque_total_variation_nm")
#: Columns before the grid's.
HEAD = ("run",)
#: Columns between the grid's and the metrics.
MIDDLE = ("seed", "status", "reason")


@dataclass(frozen=True)
class Axis:
    """One grid parameter.

    Attributes
    ----------
    label : str
        As the user wrote it (``ftc_controller:alpha``, ``rate_hz``): its runs.csv column.
    targets : tuple of (node, name)
        The parameters it sets: the named node's, or every node whose table has ``name``.
    values : tuple
        The checked values (JSON-ready: numbers, strings, bools, lists).
    """

    label: str
    targets: tuple[tuple[str, str], ...]
    values: tuple[Any, ...]


def split_values(text: str) -> list[str]:
    """``0.7,0.8`` -> ``['0.7', '0.8']``; commas inside ``[...]`` stay (``[1.0,2.0],[3.0,4.0]``)."""
    out: list[str] = []
    cur: list[str] = []
    depth = 0
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur))
    return [v.strip() for v in out]


def parse_grid_item(text: str) -> list[tuple[str, list[Any]]]:
    """One ``--grid`` argument: ``[NODE:]NAME=V1,V2,...`` (values parsed as YAML).

    Returns ``[(label, [values])]``.

    Raises
    ------
    FtcParameterError
        For a malformed item or an empty or unparsable value.
    """
    key, sep, rest = text.partition("=")
    key = key.strip()
    if not sep or not key or not rest.strip():
        raise FtcParameterError("--grid", f"expected [NODE:]NAME=V1,V2,... or a YAML file, "
                                          f"got {text!r}")
    values = []
    for item in split_values(rest):
        if not item:
            raise FtcParameterError("--grid", f"{key}: empty value in {rest!r}")
        try:
            values.append(yaml.safe_load(item))
        except yaml.YAMLError:
            raise FtcParameterError("--grid", f"{key}: cannot parse the value {item!r}") from None
    return [(key, values)]


def grid_from_data(data: Any, source: str) -> list[tuple[str, list[Any]]]:
    """A grid from parsed YAML: ``{"[NODE:]NAME": [V1, V2, ...], ...}`` (or ``{grid: {...}}``)."""
    if isinstance(data, Mapping) and set(data) == {"grid"}:
        data = data["grid"]
    if not isinstance(data, Mapping) or not data:
        raise FtcParameterError("--grid", f"{source}: expected a mapping of [NODE:]NAME to a "
                                          f"list of values")
    out = []
    for key, values in data.items():
        if not isinstance(values, list) or not values:
            raise FtcParameterError("--grid", f"{source}: {key}: expected a non-empty list of "
                                              f"values, got {values!r}")
        out.append((str(key), list(values)))
    return out


def make_axis(label: str, raw: Sequence[Any], n_joints: int) -> Axis:
    """Resolve ``[NODE:]NAME`` against the tables and check every value by its table row.

    Raises
    ------
    FtcParameterError
        Naming the grid parameter: an unknown node or parameter (with the nearest names), a
        value the table row refuses (type, range, length), or a value given twice.
    """
    node, _, name = label.rpartition(":")
    if node and node not in NODES:
        raise FtcParameterError(label, f"unknown node {node!r} in the grid (expected one of "
                                       f"{', '.join(NODES)})")
    nodes = (node,) if node else NODES
    targets = tuple((nd, name) for nd in nodes if any(s.name == name for s in TABLES[nd]))
    if not targets:
        known = sorted({s.name for nd in nodes for s in TABLES[nd]})
        near = difflib.get_close_matches(name, known, n=3)
        hint = f" (did you mean {', '.join(near)}?)" if near else ""
        where = node or "any node"
        raise FtcParameterError(label, f"unknown grid parameter: {where} has no parameter "
                                       f"{name!r}{hint}")
    checked = []
    for value in raw:
        for nd, nm in targets:
            spec = next(s for s in TABLES[nd] if s.name == nm)
            try:
                got = spec.check(value, n_joints)
            except FtcParameterError as exc:
                raise FtcParameterError(label, f"grid value {value!r} refused by "
                                               f"{nd}'s table: {exc}") from None
        checked.append(got)
    if len({json.dumps(v) for v in checked}) != len(checked):
        raise FtcParameterError(label, f"a grid value is given twice: {list(raw)!r}")
    return Axis(label, targets, tuple(checked))


def _jsonable(x: Any) -> Any:
    return json.loads(json.dumps(x))


@dataclass(frozen=True)
class Study:
    """A sweep: the scenario's parameters, the grid, the plants per point, the run options.

    Attributes
    ----------
    values : dict
        ``{node: {name: value}}``, the flat parameters of the params file (``--set``
        overrides applied), before validation: each point sets its grid values here and
        validates the whole set.
    path : str or None
        The params file (relative ``urdf_path`` values resolve against its folder).
    axes : tuple of Axis
    runs : int
        Monte Carlo plants per point; 0: the scenario's own plant, one run per point.
    seed : int
        Seed of the plant draws.
    ranges : tuple of ParamRange
    duration : float
        Simulated time per run (s).
    transient : float
        Start of the metrics' steady-state window (s).
    joints : tuple of str
    """

    values: dict[str, dict[str, Any]]
    path: str | None
    axes: tuple[Axis, ...]
    runs: int = 0
    seed: int = 0
    ranges: tuple[mc.ParamRange, ...] = mc.DEFAULT_RANGES
    duration: float = 2.0
    transient: float = 1.0
    joints: tuple[str, ...] = ()
    key: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not self.axes:
            raise FtcParameterError("--grid", "expected at least one grid parameter")
        if self.runs < 0:
            raise FtcParameterError("--runs", f"expected 0 or more plants per point, got "
                                              f"{self.runs}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise FtcParameterError("--duration", f"expected a positive number of seconds, "
                                                  f"got {self.duration!r}")
        if not (0 <= self.transient < self.duration):
            raise FtcParameterError("--transient", f"expected 0 <= transient < duration "
                                                   f"({self.duration:g} s), got "
                                                   f"{self.transient!r}")
        labels = [a.label for a in self.axes]
        if len(set(labels)) != len(labels):
            raise FtcParameterError("--grid", f"a grid parameter is given twice: {labels}")
        targets = [t for a in self.axes for t in a.targets]
        if len(set(targets)) != len(targets):
            raise FtcParameterError("--grid", f"two grid parameters set the same node "
                                              f"parameter: {labels}")
        object.__setattr__(self, "key", hashlib.sha256(
            json.dumps(self.describe(), sort_keys=True).encode()).hexdigest())

    # -- the index space --------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, ...]:
        """Values per axis."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def points(self) -> int:
        """Grid points."""
        return int(np.prod(self.shape))

    @property
    def per_point(self) -> int:
        """Runs per grid point."""
        return max(self.runs, 1)

    @property
    def total(self) -> int:
        """Runs in the study."""
        return self.points * self.per_point

    def locate(self, k: int) -> tuple[tuple[int, ...], int | None]:
        """Run ``k`` -> (value index per axis, plant index or None for the scenario's plant)."""
        if not 0 <= k < self.total:
            raise FtcParameterError("run", f"expected 0 <= run < {self.total}, got {k}")
        point, j = divmod(int(k), self.per_point)
        return tuple(int(i) for i in np.unravel_index(point, self.shape)), (
            j if self.runs else None)

    def columns(self) -> list[str]:
        """runs.csv's header."""
        return [*HEAD, *(a.label for a in self.axes), *MIDDLE,
                *(f"{j}.{m}" for j in self.joints for m in METRICS)]

    def describe(self) -> dict[str, Any]:
        """What makes the study this study (JSON-ready); its hash is :attr:`key`."""
        return {"values": _jsonable(self.values), "path": self.path,
                "grid": [{"label": a.label, "targets": [list(t) for t in a.targets],
                          "values": _jsonable(list(a.values))} for a in self.axes],
                "runs": self.runs, "seed": self.seed,
                "ranges": [{"name": r.name, "mode": r.mode, "low": r.low, "high": r.high}
                           for r in self.ranges] if self.runs else [],
                "duration_s": self.duration, "transient_s": self.transient,
                "joints": list(self.joints), "columns": self.columns()}

    # -- one run ----------------------------------------------------------------------------
    def point_scenario(self, point: tuple[int, ...]) -> ScenarioFile:
        """The checked scenario of a grid point (raises FtcParameterError)."""
        values = {node: dict(v) for node, v in self.values.items()}
        for axis, i in zip(self.axes, point):
            for node, name in axis.targets:
                values[node][name] = axis.values[i]
        return scenario_from_values(values, self.path)

    def run(self, k: int, cache: MutableMapping[Any, Any] | None = None) -> dict[str, Any]:
        """Run ``k``: its row of runs.csv (``{column: value}``, metrics None when failed).

        ``cache`` (the caller's) keeps each point's checked scenario, or its refusal, for the
        other runs of that point.
        """
        point, j = self.locate(k)
        row: dict[str, Any] = {"run": int(k)}
        for axis, i in zip(self.axes, point):
            row[axis.label] = axis.values[i]
        row["seed"] = j
        cache = {} if cache is None else cache
        ckey = (self.key, point)
        if ckey not in cache:
            try:
                cache[ckey] = self.point_scenario(point)
            except FtcError as exc:
                cache[ckey] = f"point refused: {exc}"
        sc = cache[ckey]
        metrics: Mapping[str, Any] | None = None
        if isinstance(sc, str):
            reason = sc
        else:
            reason, metrics = self._simulate(sc, j)
        row["status"] = "ok" if metrics is not None else "failed"
        row["reason"] = " ".join(reason.split())     # one line: runs.csv is read by lines
        for jn in self.joints:
            for m in METRICS:
                row[f"{jn}.{m}"] = None if metrics is None else metrics["joints"][jn][m]
        return row

    def _simulate(self, sc: ScenarioFile, j: int | None) -> tuple[str, Mapping[str, Any] | None]:
        if j is not None:
            try:
                plant, _, _ = mc.draw_plant(sc, self.ranges, self.seed, j)
            except FtcError as exc:
                return f"no plant: {exc}", None
            sc = mc.with_plant(sc, plant)
        try:
            with np.errstate(all="ignore"):
                r = simulate(sc, self.duration)
        except (FtcError, FloatingPointError, ZeroDivisionError, OverflowError,
                np.linalg.LinAlgError) as exc:
            return f"{type(exc).__name__}: {exc}", None
        bad = nonfinite(r.t, {"q": r.q, "velocity estimate": r.p2, "torque": r.tau},
                        list(self.joints))
        if bad:
            return bad, None
        return "", compute_metrics(r.t, r.q, r.qd, r.tau, list(self.joints), v=r.v,
                                   v_hat=r.p2, transient=self.transient)


def nonfinite(t: np.ndarray, arrays: Mapping[str, np.ndarray], joints: Sequence[str]) -> str:
    """``""``, or where the first NaN / inf of a run is: ``non-finite torque at t = 0.123 s
    (joint2)``."""
    first: tuple[float, str, str] | None = None
    for what, arr in arrays.items():
        bad = ~np.isfinite(np.asarray(arr))
        if bad.any():
            i, jj = np.argwhere(bad)[0]
            cand = (float(t[i]), what, joints[jj])
            if first is None or cand[0] < first[0]:
                first = cand
    if first is None:
        return ""
    return f"non-finite {first[1]} at t = {first[0]:.6g} s ({first[2]})"


def build_study(values: Mapping[str, Mapping[str, Any]], path: str | None,
                grid: Iterable[tuple[str, list[Any]]], joints: Sequence[str], **options: Any
                ) -> Study:
    """A :class:`Study` from the flat node values and the parsed ``--grid`` items."""
    axes = tuple(make_axis(label, raw, len(joints)) for label, raw in grid)
    return Study({n: dict(v) for n, v in values.items()}, path, axes, joints=tuple(joints),
                 **options)


# --- rows as text ----------------------------------------------------------------------------

def cell(value: Any) -> str:
    """A runs.csv cell: floats as ``repr`` (round-trips exactly), None as empty, lists as JSON."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return json.dumps(list(value))
    return str(value)


def row_cells(study: Study, row: Mapping[str, Any]) -> list[str]:
    """A row in the order of :meth:`Study.columns`."""
    return [cell(row[c]) for c in study.columns()]


# --- what the runs say ------------------------------------------------------------------------

def _worst_joint(row: Mapping[str, Any], joints: Sequence[str], metric: str) -> float:
    vals = [row[f"{j}.{metric}"] for j in joints]
    if any(v is None or v == "" for v in vals):
        return math.nan
    return max(float(v) for v in vals)


def per_point(study: Study, rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per grid point: its values, runs ok and failed, and per metric (the worst joint of each
    run) the worst case (max over the point's runs) and the median.

    ``rows`` may be runs.csv's (strings) or :meth:`Study.run`'s, and is read once (a
    stream: only the worst-joint figures of each run are kept). A settling time that is
    missing (not settled) counts as +inf.
    """
    runs = [0] * study.points
    ok = [0] * study.points
    reasons: list[set[str]] = [set() for _ in range(study.points)]
    vals: dict[str, list[list[float]]] = {m: [[] for _ in range(study.points)]
                                          for m in METRICS}
    for r in rows:
        p = int(r["run"]) // study.per_point
        runs[p] += 1
        if r["status"] != "ok":
            if len(reasons[p]) < 3:
                reasons[p].add(str(r["reason"]))
            continue
        ok[p] += 1
        for m in METRICS:
            vals[m][p].append(_worst_joint(r, study.joints, m))
    out = []
    for p in range(study.points):
        idx = tuple(int(i) for i in np.unravel_index(p, study.shape))
        entry: dict[str, Any] = {
            "point": p, "index": list(idx),
            "values": {a.label: a.values[i] for a, i in zip(study.axes, idx)},
            "runs": runs[p], "ok": ok[p], "failed": runs[p] - ok[p],
            "reasons": sorted(reasons[p])}
        for m in METRICS:
            v = np.array(vals[m][p], dtype=float)
            if m == "settling_time_s":
                v = np.where(np.isnan(v), math.inf, v)
            fin = v[~np.isnan(v)]
            entry[m] = {"worst": float(fin.max()) if fin.size else None,
                        "median": float(np.median(fin)) if fin.size else None}
        out.append(entry)
    return out


@dataclass(frozen=True)
class Constraint:
    """``METRIC<=VALUE`` on a point's worst case (the worst joint of its worst run)."""

    metric: str
    limit: float

    @classmethod
    def parse(cls, text: str) -> Constraint:
        """``torque_total_variation_nm<=500`` (raises FtcParameterError)."""
        name, sep, lim = text.partition("<=")
        name = name.strip()
        if not sep or name not in METRICS:
            raise FtcParameterError("--constraint", f"expected METRIC<=VALUE with METRIC one "
                                                    f"of {', '.join(METRICS)}, got {text!r}")
        try:
            limit = float(lim)
        except ValueError:
            raise FtcParameterError("--constraint", f"{text!r}: the limit is not a number") from None
        return cls(name, limit)

    def text(self) -> str:
        """As written."""
        return f"worst-case {self.metric} <= {self.limit:g}"


def best_point(points: Sequence[Mapping[str, Any]], objective: str,
               constraints: Sequence[Constraint]) -> tuple[Mapping[str, Any] | None, list[Any]]:
    """The point with the least worst-case ``objective`` among those whose every run is ok
    and which meet every constraint; and the points ranked (best first)."""
    feasible = []
    for p in points:
        if p["runs"] == 0 or p["failed"] or p[objective]["worst"] is None:
            continue
        if all(p[c.metric]["worst"] is not None and p[c.metric]["worst"] <= c.limit
               for c in constraints):
            feasible.append(p)
    ranked = sorted(feasible, key=lambda p: (p[objective]["worst"], p["point"]))
    return (ranked[0] if ranked else None), ranked
