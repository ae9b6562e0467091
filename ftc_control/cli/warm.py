"""Compile numba's kernels into its cache once, at install: ``python -m ftc_control.cli.warm``.

numba compiles a kernel on its first call and keeps the machine code in its cache
(``cache=True``: the ``__pycache__`` folder beside each module). Into an empty cache the first
start of a node compiled every kernel it uses: 38 s before the first message of
``velocity_observer`` after a fresh install (issue 25). The set-up runs this module instead,
so that the nodes and ``ftc sim`` find the cache filled:

- ``make setup`` runs it after installing the package (editable: the cache is the source
  tree's ``__pycache__`` folders);
- ``colcon build`` (and any ``setup.py install``) runs it through the package's own install
  step in setup.py, against the installed copy (the cache is the install's).

It loads what the nodes load for every shipped scenario
(:func:`ftc_control.cli.demo.warm_shipped_kernels`: the nodes' own warm-ups), then the
compiled closed loop and the Python loop of :func:`~ftc_control.core.simulation.closed_loop.
simulate` once each. A later run finds everything in the cache and takes seconds.
"""
from __future__ import annotations

import argparse
import sys
import time


def warm(log: bool = True) -> float:
    """Load (compile, into an empty cache) the kernels; returns the CPU seconds it took."""
    from ftc_control.cli.demo import warm_shipped_kernels
    from ftc_control.core.simulation.closed_loop import simulate
    from ftc_control.core.simulation.scenario import load_scenario, scenario_path

    start = time.process_time()

    def say(what: str) -> None:
        if log:
            print(f"ftc_control: numba kernels: {what} ({time.process_time() - start:.1f} s "
                  f"CPU)", file=sys.stderr, flush=True)

    say("compiling into the cache (once per install)")
    files = warm_shipped_kernels()
    say(f"the nodes' kernels for {len(files)} shipped scenarios")
    sc = load_scenario(scenario_path("oftc1"))
    simulate(sc, 0.002, engine="compiled")    # one kernel for every scenario (same types)
    simulate(sc, 0.002, engine="python")
    say("the compiled closed loop and the Python loop")
    return time.process_time() - start


def main(argv: list[str] | None = None) -> int:
    """Command line: ``python -m ftc_control.cli.warm [--quiet]``."""
    ap = argparse.ArgumentParser(prog="python -m ftc_control.cli.warm",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--quiet", action="store_true", help="no progress output")
    args = ap.parse_args(argv)
    warm(log=not args.quiet)
    return 0


if __name__ == "__main__":
    sys.exit(main())
