"""Monte Carlo robustness: closed-loop runs over plants drawn inside stated ranges.

The ranges are data (:class:`ParamRange`): each names a parameter of the plant_simulator
table and how to draw it relative to the scenario's value, element by element, so that a
model with other parameters (a URDF payload, say) gets its own list (``ftc montecarlo
--ranges FILE``). :data:`DEFAULT_RANGES` are those of issue 11 for the two-link arm of
(49): each inertia parameter ±50 %, friction ±100 %, disturbance amplitude 0-3 times, and
an initial error up to ±0.3 rad around ``q_d(0)``.

A draw that the plant rejects (an inertia matrix that is not positive definite for some
``q``) is drawn again. Every draw comes from a generator seeded with ``(seed, run)``, so run
``k`` gets the same plant whatever the number of runs or workers. Two versions of the
controller (say explicit and implicit) run on the same plants: the comparison is paired.
No processes here: ``ftc montecarlo`` spreads :func:`run_one` over the cores.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ftc_control.core.simulation.metrics import settling_time
from ftc_control.core.simulation.scenario import (TABLES, ScenarioFile, build_node_objects,
                                                  validate_node)
from ftc_control.core.simulation.closed_loop import simulate
from ftc_control.errors import FtcError, FtcParameterError

MODES = ("scale", "offset", "around_reference")
#: Redraws allowed per run before the ranges are declared infeasible.
MAX_REDRAWS = 200


@dataclass(frozen=True)
class ParamRange:
    """How one plant parameter is drawn, per element, uniformly in ``[low, high]``.

    Attributes
    ----------
    name : str
        A parameter of the plant_simulator table (``model.inertia``, ...).
    mode : {"scale", "offset", "around_reference"}
        ``scale``: the scenario's value times the draw; ``offset``: plus the draw;
        ``around_reference``: ``q_d(0)`` plus the draw (for ``initial_position``: an
        initial error).
    low, high : float
        Bounds of the uniform draw, ``low <= high``.
    """

    name: str
    mode: str
    low: float
    high: float

    def __post_init__(self) -> None:
        plant_names = {s.name: s for s in TABLES["plant_simulator"]}
        spec = plant_names.get(self.name)
        if spec is None or spec.kind not in ("double", "double_array"):
            raise FtcParameterError("ranges", f"{self.name!r} is not a numeric parameter of "
                                              f"plant_simulator")
        if self.mode not in MODES:
            raise FtcParameterError("ranges", f"{self.name}: expected a mode among "
                                              f"{', '.join(MODES)}, got {self.mode!r}")
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low <= self.high):
            raise FtcParameterError("ranges", f"{self.name}: expected finite low <= high, got "
                                              f"[{self.low!r}, {self.high!r}]")
        if self.mode == "around_reference" and self.name != "initial_position":
            raise FtcParameterError("ranges", f"{self.name}: around_reference applies to "
                                              f"initial_position only")


DEFAULT_RANGES: tuple[ParamRange, ...] = (
    ParamRange("model.inertia", "scale", 0.5, 1.5),
    ParamRange("model.viscous_friction", "scale", 0.0, 2.0),
    ParamRange("model.coulomb_friction", "scale", 0.0, 2.0),
    ParamRange("disturbance.amplitude", "scale", 0.0, 3.0),
    ParamRange("initial_position", "around_reference", -0.3, 0.3),
)


def ranges_from_data(data: Any) -> tuple[ParamRange, ...]:
    """Ranges from parsed YAML: ``[{name, mode, low, high}, ...]`` (or ``{ranges: [...]}``)."""
    if isinstance(data, Mapping) and "ranges" in data:
        data = data["ranges"]
    if not isinstance(data, Sequence) or isinstance(data, (str, bytes)) or not data:
        raise FtcParameterError("ranges", "expected a list of {name, mode, low, high}")
    out = []
    for item in data:
        if not isinstance(item, Mapping) or set(item) != {"name", "mode", "low", "high"}:
            raise FtcParameterError("ranges", f"expected {{name, mode, low, high}}, got {item!r}")
        try:
            low, high = float(item["low"]), float(item["high"])
        except (TypeError, ValueError):
            raise FtcParameterError("ranges", f"low and high must be numbers in {item!r}") from None
        out.append(ParamRange(str(item["name"]), str(item["mode"]), low, high))
    return tuple(out)


def draw_plant(sc: ScenarioFile, ranges: Sequence[ParamRange], seed: int, run: int
               ) -> tuple[dict[str, Any], dict[str, Any], int]:
    """Plant parameters of run ``run``: a checked plant_simulator set and the values drawn.

    Returns
    -------
    params : dict
        The scenario's plant_simulator parameters with the drawn values (validated).
    drawn : dict
        ``{name: list of values}`` for the table of runs.
    redraws : int
        How many draws the plant rejected first.

    Raises
    ------
    FtcParameterError
        If :data:`MAX_REDRAWS` draws in a row are rejected (the ranges are infeasible).
    """
    base = sc.params["plant_simulator"]
    ref = build_node_objects("ftc_controller", sc.params["ftc_controller"])["reference"]
    qd0 = ref(0.0)[0]
    rng = np.random.default_rng((int(seed), int(run)))
    last: Exception | None = None
    for attempt in range(MAX_REDRAWS):
        values = dict(base)
        drawn: dict[str, Any] = {}
        for r in ranges:
            cur = np.atleast_1d(np.asarray(base[r.name], dtype=float))
            x = rng.uniform(r.low, r.high, size=cur.shape)
            if r.mode == "scale":
                new = cur * x
            elif r.mode == "offset":
                new = cur + x
            else:
                new = qd0 + x
            val = new.tolist() if np.ndim(base[r.name]) else float(new[0])
            values[r.name] = val
            drawn[r.name] = np.atleast_1d(new).tolist()
        try:
            return validate_node("plant_simulator", values), drawn, attempt
        except FtcParameterError as exc:
            last = exc
    raise FtcParameterError("ranges", f"{MAX_REDRAWS} draws in a row were rejected by the "
                                      f"plant (last: {last}); narrow the ranges")


def with_plant(sc: ScenarioFile, plant: Mapping[str, Any]) -> ScenarioFile:
    """The scenario with another checked plant_simulator parameter set."""
    params = dict(sc.params)
    params["plant_simulator"] = dict(plant)
    return ScenarioFile(sc.path, params)


def run_one(sc: ScenarioFile, duration: float, *, transient: float = 1.0, band: float = 0.01,
            hold: float = 0.5) -> dict[str, Any]:
    """One closed-loop run and its figures (a diverging run is reported, not raised).

    Parameters
    ----------
    sc : ScenarioFile
    duration : float
        Simulated time (s).
    transient : float
        Start of the window of the RMS figures (s).
    band : float
        Settling band (rad): settled means ``|e| <= band`` on every joint from some time
        on, held for at least ``hold`` s before the end.
    hold : float
        Minimum hold (s).

    Returns
    -------
    dict
        ``settled`` (bool), ``diverged`` (bool), and per joint lists ``rms_error_rad``,
        ``max_error_rad``, ``torque_variation_nm_s`` (total variation per second),
        ``peak_torque_nm``, ``rms_velocity_error_rad_s``, ``settling_time_s``.
    """
    n = len(sc.params["ftc_controller"]["joints"])
    nan = [float("nan")] * n
    try:
        with np.errstate(all="ignore"):
            r = simulate(sc, duration)
    except (FtcError, FloatingPointError, ZeroDivisionError, OverflowError):
        return {"settled": False, "diverged": True, "rms_error_rad": nan, "max_error_rad": nan,
                "torque_variation_nm_s": nan, "peak_torque_nm": nan,
                "rms_velocity_error_rad_s": nan, "settling_time_s": [None] * n}
    t = r.t
    e = r.q - r.qd
    finite = bool(np.all(np.isfinite(e)) and np.all(np.isfinite(r.tau)))
    m = t >= t[0] + transient
    span = max(float(t[-1] - t[m][0]), 1e-12) if m.any() else float("nan")
    with np.errstate(all="ignore"):
        rms = np.sqrt(np.mean(e[m] ** 2, axis=0))
        mx = np.max(np.abs(e[m]), axis=0)
        tv = np.sum(np.abs(np.diff(r.tau[m], axis=0)), axis=0) / span
        peak = np.max(np.abs(r.tau), axis=0)
        verr = np.sqrt(np.mean((r.p2[m] - r.v[m]) ** 2, axis=0))
    settle = [settling_time(t, e[:, j], band, min_hold=hold) if finite else None
              for j in range(n)]
    diverged = not finite or bool(np.any(np.abs(e) > 10.0))
    return {"settled": (not diverged) and all(s is not None for s in settle),
            "diverged": diverged,
            "rms_error_rad": rms.tolist(), "max_error_rad": mx.tolist(),
            "torque_variation_nm_s": tv.tolist(), "peak_torque_nm": peak.tolist(),
            "rms_velocity_error_rad_s": verr.tolist(), "settling_time_s": settle}


def summarize(runs: Sequence[Mapping[str, Any]], joints: Sequence[str], *, worst: int = 5
              ) -> dict[str, Any]:
    """Share settled, quantiles of the figures, and the worst runs of one version.

    Parameters
    ----------
    runs : sequence of dict
        :func:`run_one` results, each with ``run`` (index) and ``drawn`` added.
    joints : sequence of str
    worst : int
        How many of the worst runs (largest RMS error over the joints) to list.

    Returns
    -------
    dict (JSON-ready)
    """
    k = len(runs)
    settled = sum(1 for r in runs if r["settled"])
    diverged = sum(1 for r in runs if r["diverged"])
    out: dict[str, Any] = {"runs": k, "settled": settled, "share_settled": settled / k if k else 0.0,
                           "diverged": diverged, "joints": {}}
    qs = (0.05, 0.5, 0.95)
    for j, name in enumerate(joints):
        row: dict[str, Any] = {}
        for key in ("rms_error_rad", "max_error_rad", "torque_variation_nm_s",
                    "rms_velocity_error_rad_s"):
            vals = np.array([r[key][j] for r in runs], dtype=float)
            fin = vals[np.isfinite(vals)]
            row[key] = {"p05": float(np.quantile(fin, qs[0])) if fin.size else None,
                        "median": float(np.quantile(fin, qs[1])) if fin.size else None,
                        "p95": float(np.quantile(fin, qs[2])) if fin.size else None,
                        "max": float(fin.max()) if fin.size else None,
                        "finite_runs": int(fin.size)}
        out["joints"][name] = row

    def badness(r: Mapping[str, Any]) -> float:
        vals = np.asarray(r["rms_error_rad"], dtype=float)
        return math.inf if (r["diverged"] or not np.all(np.isfinite(vals))) else float(vals.max())

    order = sorted(runs, key=badness, reverse=True)[:worst]
    out["worst"] = [{"run": r["run"], "rms_error_rad": r["rms_error_rad"],
                     "settled": r["settled"], "diverged": r["diverged"], "drawn": r["drawn"]}
                    for r in order]
    return out


@dataclass(frozen=True)
class MonteCarloStudy:
    """``ftc montecarlo``'s runs, numbered: run ``i`` is plant ``i // V`` under version
    ``i % V`` (``V`` versions), the plant drawn from ``(seed, i // V)`` around the first
    version's plant section (:func:`draw_plant`), so a run depends on its index alone.

    Attributes
    ----------
    versions : tuple of ScenarioFile
    ranges : tuple of ParamRange
    seed : int
    plants : int
    duration, transient, band, hold : float
        As :func:`run_one` takes them (s, s, rad, s).
    key : str
        Names the study in a cache (the caller's choice).
    """

    versions: tuple[ScenarioFile, ...]
    ranges: tuple[ParamRange, ...]
    seed: int
    plants: int
    duration: float
    transient: float = 1.0
    band: float = 0.01
    hold: float = 0.5
    key: str = "montecarlo"

    @property
    def total(self) -> int:
        """Runs: plants x versions."""
        return self.plants * len(self.versions)

    def run(self, i: int, cache: dict[Any, Any] | None = None) -> dict[str, Any]:
        """:func:`run_one` of run ``i``; ``cache`` (the caller's) keeps the drawn plants."""
        k, v = divmod(int(i), len(self.versions))
        cache = {} if cache is None else cache
        ckey = (self.key, "plant", k)
        if ckey not in cache:
            cache[ckey] = draw_plant(self.versions[0], self.ranges, self.seed, k)[0]
        sc = with_plant(self.versions[v], cache[ckey])
        return run_one(sc, self.duration, transient=self.transient, band=self.band,
                       hold=self.hold)
