"""The report's offline studies: the simulations behind its sensitivity and implicit sections.

A study is one offline simulation of a shipped or given scenario with a few overrides (the
other control rate, a boundary layer, no payload, one period of command delay, the implicit
version): :func:`plan` lists every study a report of some scenarios needs, each under the key
the report reads it by; :func:`start` runs them, and :meth:`Running.results` collects them.

Three things keep that cheap without changing a number:

* studies of the same parameters and duration are one simulation (the scenario's own run
  at the study length is both its "same rate" row and its explicit row);
* a study of a main run's own parameters is the first samples of that run: the closed loop
  is causal, so its prefix is, bit for bit, the shorter run (:func:`prefix`);
* with ``workers``, the studies run in worker processes (forked: the parent's imports and
  compiled kernels come along), while the parent simulates the main run.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Hashable, Mapping, Sequence

import numpy as np

from ftc_control.core.simulation.closed_loop import SimResult, sample_count, simulate
from ftc_control.core.simulation.scenario import (ScenarioFile, apply_overrides, config_dir,
                                                  load_scenario, parse_scenario)
from ftc_control.report.data import RunData

__all__ = ["Study", "plan", "other_rate", "implicit_pairs", "start", "Running", "prefix",
           "fingerprint", "with_overrides"]

#: Boundary layers (rad/s) of the report's chattering study, claim 3.
BOUNDARY_LAYERS = (0.05, 0.5)
#: The versions of the explicit-implicit study (label, command delay in periods).
VERSIONS = (("explicit", 0), ("explicit, delay 1", 1), ("implicit", 0), ("implicit, delay 1", 1))


@dataclass(frozen=True, eq=False)
class Study:
    """One offline simulation of the report.

    Attributes
    ----------
    key : tuple
        Where the report reads it: ``("sensitivity", scenario, "other_rate")``,
        ``("sensitivity", scenario, "sat", 0.05)``, ``("implicit", base, "explicit, delay 1")``.
    scenario : ScenarioFile
        The checked parameter sets, overrides applied.
    duration : float
        Simulated time (s).
    """

    key: tuple[Hashable, ...]
    scenario: ScenarioFile
    duration: float
    _print: str = field(init=False, repr=False, default="")

    def __post_init__(self) -> None:
        object.__setattr__(self, "_print", fingerprint(self.scenario))

    @property
    def identity(self) -> tuple[str, float]:
        """Studies with the same identity are the same simulation."""
        return self._print, float(self.duration)


def fingerprint(sc: ScenarioFile) -> str:
    """The checked parameter sets of a scenario as one canonical string."""
    def plain(v: Any) -> Any:
        if isinstance(v, np.ndarray):
            return v.tolist()
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v
    return json.dumps({node: {k: plain(v) for k, v in sorted(values.items())}
                       for node, values in sorted(sc.params.items())}, sort_keys=True,
                      default=str)


def with_overrides(sc: ScenarioFile, overrides: Sequence[str]) -> ScenarioFile:
    """The scenario with ``NODE:NAME=VALUE`` overrides (``NAME=VALUE``: every node holding it)."""
    doc: dict[str, Any] = {node: {"ros__parameters": dict(values)}
                           for node, values in sc.params.items()}
    expanded = []
    for item in overrides:   # a shared key is stored in every node's checked set
        key = item.partition("=")[0]
        if ":" in key:
            expanded.append(item)
        else:
            expanded += [f"{node}:{item}" for node, values in sc.params.items() if key in values]
    return parse_scenario(apply_overrides(doc, expanded), sc.path)


def implicit_pairs(params: Mapping[str, ScenarioFile]
                   ) -> list[tuple[str, ScenarioFile, ScenarioFile]]:
    """(name, explicit, implicit) scenario pairs for the report's explicit-implicit section.

    A scenario ``X`` pairs with the shipped ``X_implicit`` and ``X_implicit`` with ``X``
    (from config/); each pair once.
    """
    out: list[tuple[str, ScenarioFile, ScenarioFile]] = []
    seen = set()
    for name, sc in params.items():
        base = name[: -len("_implicit")] if name.endswith("_implicit") else name
        if base in seen or sc.params["ftc_controller"]["law"] != "oftc":
            continue
        exp_path = config_dir() / f"{base}.yaml"
        imp_path = config_dir() / f"{base}_implicit.yaml"
        if not (exp_path.is_file() and imp_path.is_file()):
            continue
        explicit = sc if name == base else load_scenario(exp_path)
        implicit = sc if name != base else load_scenario(imp_path)
        out.append((base, explicit, implicit))
        seen.add(base)
    return out


def other_rate(sc: ScenarioFile) -> tuple[float, int]:
    """The other control rate of the rate study (10 kHz, or 1 kHz from 10 kHz up) and the
    plant substeps that keep its integration step."""
    rate = float(sc.params["ftc_controller"]["rate_hz"])
    other = 10000.0 if rate < 10000.0 else 1000.0
    plant_rate = rate * int(sc.params["plant_simulator"]["substeps"])
    return other, max(1, int(round(plant_rate / other)))


def plan(params: Mapping[str, ScenarioFile], duration: float) -> list[Study]:
    """Every study a report of these scenarios needs, ``duration`` seconds each.

    Per scenario: ``same_rate`` (as it is), ``other_rate`` (10 kHz, or 1 kHz from 10 kHz up,
    the plant at the same fine step), ``no_payload`` (a URDF plant carrying one), ``sat``
    with each of :data:`BOUNDARY_LAYERS` (OFTC laws); per explicit-implicit pair the four
    :data:`VERSIONS`.
    """
    studies: list[Study] = []
    for name, sc in params.items():
        other, sub_other = other_rate(sc)
        key = ("sensitivity", name)
        studies.append(Study(key + ("same_rate",), sc, duration))
        studies.append(Study(key + ("other_rate",), with_overrides(
            sc, [f"rate_hz={other}", f"plant_simulator:substeps={sub_other}"]), duration))
        if sc.params["plant_simulator"].get("model.payload.link"):
            studies.append(Study(key + ("no_payload",), with_overrides(
                sc, ["plant_simulator:model.payload.link=''"]), duration))
        if sc.params["ftc_controller"]["law"] == "oftc":
            for d in BOUNDARY_LAYERS:
                studies.append(Study(key + ("sat", d), with_overrides(
                    sc, ["ftc_controller:switching=sat",
                         f"ftc_controller:boundary_layer={d}"]), duration))
    for base, explicit, implicit in implicit_pairs(params):
        for label, delay in VERSIONS:
            sc = explicit if label.startswith("explicit") else implicit
            if delay:
                sc = with_overrides(sc, [f"plant_simulator:command_delay={delay}"])
            studies.append(Study(("implicit", base, label), sc, duration))
    return studies


def prefix(result: SimResult, n: int) -> SimResult:
    """The first ``n`` samples of a run: the run of that length (the loop is causal)."""
    def cut(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[:n]
    return SimResult(result.stamp_ns[:n], result.q[:n], result.v[:n], result.q_meas[:n],
                     result.p1[:n], result.p2[:n], result.qd[:n], result.vd[:n],
                     result.ad[:n], result.tau[:n], result.u[:n], list(result.joints),
                     result.scenario, cut(result.tau_command))


def run_study(sc: ScenarioFile, duration: float) -> tuple[RunData, float]:
    """One study's simulation (diverging runs give their non-finite numbers, not an error),
    and the seconds it took."""
    t0 = time.perf_counter()
    with np.errstate(all="ignore"):
        run = RunData.from_sim(simulate(sc, duration))
    return run, time.perf_counter() - t0


class Running:
    """Studies under way (:func:`start`); :meth:`results` waits for them."""

    def __init__(self, studies: Sequence[Study], futures: Mapping[tuple[str, float], Any],
                 pool: ProcessPoolExecutor | None) -> None:
        self.studies = list(studies)
        self._futures = dict(futures)
        self._pool = pool
        #: Simulations run for the studies, and their seconds in all (set by :meth:`results`).
        self.simulations = 0
        self.seconds = 0.0

    def results(self, main: Sequence[tuple[ScenarioFile, SimResult]] = ()
                ) -> dict[tuple[Hashable, ...], RunData]:
        """Each study's run, by key. ``main``: (scenario, its run) pairs whose prefixes
        stand for studies of the same parameters (those were not started)."""
        done: dict[tuple[str, float], RunData] = {}
        for sc, res in main:
            for s in self.studies:
                if s.identity[0] == fingerprint(sc) and s.identity not in done:
                    n = sample_count(sc, s.duration)
                    if n <= res.stamp_ns.shape[0]:
                        done[s.identity] = RunData.from_sim(prefix(res, n))
        runs: list[tuple[tuple[str, float], tuple[RunData, float]]] = []
        try:
            for ident, fut in self._futures.items():
                if ident not in done:
                    runs.append((ident, fut.result()))
        finally:
            self.close()
        missing = {s.identity for s in self.studies} - set(done) - {i for i, _ in runs}
        for ident in missing:   # left for a main run that turned out too short
            sc = next(s.scenario for s in self.studies if s.identity == ident)
            runs.append((ident, run_study(sc, ident[1])))
        for ident, (run, seconds) in runs:
            done[ident] = run
            self.simulations += 1
            self.seconds += seconds
        return {s.key: done[s.identity] for s in self.studies}

    def close(self) -> None:
        """Stop the workers (studies not collected are dropped)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def start(studies: Sequence[Study], *, workers: int = 0,
          main: Sequence[tuple[ScenarioFile, float]] = (), nice: int = 0) -> Running:
    """Start the studies: each distinct simulation once, in ``workers`` forked processes
    (0: at :meth:`Running.results`, in this process).

    ``main``: (scenario, duration) of runs the caller makes itself; a study of the same
    parameters no longer than such a run is not started (its prefix will stand for it).
    ``nice``: the workers' niceness increment (``ftc demo`` runs them at 19 beside the live
    graph, which then keeps the cores it needs).
    """
    skip = {fingerprint(sc): d for sc, d in main}
    todo: dict[tuple[str, float], Study] = {}
    for s in studies:
        ident = s.identity
        if ident in todo or (ident[0] in skip and ident[1] <= skip[ident[0]]):
            continue
        todo[ident] = s
    pool = None
    futures: dict[tuple[str, float], Any] = {}
    if workers > 0 and todo:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(todo)),
                                   mp_context=multiprocessing.get_context("fork"),
                                   initializer=os.nice if nice else None,
                                   initargs=(nice,) if nice else ())
        # the longest first: the pool ends when its last study does
        order = sorted(todo.items(), key=lambda kv: -_cost(kv[1]))
        for ident, s in order:
            futures[ident] = pool.submit(run_study, s.scenario, s.duration)
    else:
        for ident, s in todo.items():
            futures[ident] = _Deferred(s)
    return Running(studies, futures, pool)


class _Deferred:
    """A study run in this process when its result is asked for."""

    def __init__(self, study: Study) -> None:
        self.study = study

    def result(self) -> tuple[RunData, float]:
        return run_study(self.study.scenario, self.study.duration)


def _cost(s: Study) -> float:
    """Samples times plant substeps: the relative cost of a study."""
    p = s.scenario.params["plant_simulator"]
    return sample_count(s.scenario, s.duration) * float(p["substeps"])
