"""`bicopter-sitl` with one fault planted, for the robustness tests: ``python faulty_sitl.py FAULT ARGS...``.

FAULT is one of:
- ``handler``: handling SET_POSITION_TARGET_LOCAL_NED and SET_MESSAGE_INTERVAL raises;
- ``loop-dies``: the autopilot's step (a tick, or a block of them) raises once sim time passes 1 s;
- ``loop-stuck``: the step blocks forever (waiting on a lock nobody releases) once sim time passes 1 s;
- ``loop-busy``: the step spins forever in Python once sim time passes 1 s.
Each prints ``PLANTED <time.monotonic()>`` on stderr the moment the fault fires (the clock is the
machine's, shared with the test process).
"""

import sys
import threading
import time

from sitl import cli
from sitl.autopilot.commander import Autopilot
from sitl.link.scheduler import StreamScheduler
from sitl.link.setpoints import Setpoints


def planted() -> None:
    print(f"PLANTED {time.monotonic():.6f}", file=sys.stderr, flush=True)


def main() -> None:
    fault, argv = sys.argv[1], sys.argv[2:]
    advance = Autopilot.advance
    if fault == "handler":
        def broken(self, *_args):
            planted()
            raise RuntimeError("planted fault in a message handler")
        Setpoints.position_target = broken
        StreamScheduler.set_interval = broken
    elif fault in ("loop-dies", "loop-stuck", "loop-busy"):
        def faulty_advance(self, n):
            if self.t_s > 1.0:
                planted()
                if fault == "loop-dies":
                    raise RuntimeError("planted fault in the loop")
                if fault == "loop-stuck":
                    lock = threading.Lock()
                    lock.acquire()
                    lock.acquire()  # never returns
                while True:
                    pass
            return advance(self, n)
        Autopilot.advance = faulty_advance
    else:
        raise SystemExit(f"unknown fault {fault!r}")
    sys.exit(cli.sitl_main(argv))


if __name__ == "__main__":
    main()
