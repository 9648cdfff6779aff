"""Compile, or load from numba's cache, every kernel the vehicle and the sweeps run, and time it.

A container image runs this at build time (``python -m sitl.tools.warm_up``) so that its vehicle answers
within seconds of ``docker run`` and its Dask workers fly their first chunk without compiling: the cache
lands in ``__pycache__`` beside the installed modules (:mod:`sitl.jit`), where the same user finds it at
run time. On a machine whose cache is warm it takes about a second.
"""

from __future__ import annotations

import argparse
import sys
import time


def warm_up() -> dict[str, float]:
    """Every kernel a vehicle process and a sweep worker call, on scratch state; wall seconds per part."""
    from sitl.model.config import load_config
    from sitl.sim import offline
    from sitl.sim.vehicle import Vehicle
    from sitl.tools.paper import flight_reference

    seconds = {}
    start = time.perf_counter()
    config = load_config()
    Vehicle(config).warm_up()
    seconds["vehicle"] = time.perf_counter() - start
    start = time.perf_counter()
    offline.run_batch(config, flight_reference("circle", 0.2), 0.2, 2, record_every=0)
    offline.run_batch(config, flight_reference("circle", 0.2), 0.2, 2, record_every=1)
    seconds["batch"] = time.perf_counter() - start
    return seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl.tools.warm_up", description=__doc__.split("\n\n")[0])
    parser.parse_args(argv)
    seconds = warm_up()
    print("compiled or loaded: " + ", ".join(f"{name} {s:.1f} s" for name, s in seconds.items()), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
