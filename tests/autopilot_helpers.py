"""Drive an Autopilot in sim time from the tests."""

from sitl.autopilot.commander import Autopilot
from sitl.contract.geodesy import Home
from sitl.model.config import SimConfig, load_config
from sitl.sim.vehicle import MAX_BLOCK_TICKS, Vehicle


def new_autopilot(seed: int, config: SimConfig | None = None, home: Home | None = None) -> Autopilot:
    """A vehicle on the ground at home, its noise seeded, with the packaged configuration by default."""
    return Autopilot(Vehicle(config or load_config(), seed=seed), home=home)


def run_for(ap: Autopilot, seconds: float) -> None:
    """Fly ``seconds`` of sim time in blocks of ticks, as the vehicle process does (the same flight as
    tick by tick: :meth:`Autopilot.advance`)."""
    left = round(seconds / ap.vehicle.dt_s)
    while left > 0:
        left -= ap.advance(ap.block_ticks(min(left, MAX_BLOCK_TICKS)))


def run_until(ap: Autopilot, condition, timeout_s: float) -> bool:
    """Tick until ``condition()`` holds; False if it never did within ``timeout_s`` of sim time."""
    for _ in range(round(timeout_s / ap.vehicle.dt_s)):
        ap.tick()
        if condition():
            return True
    return False
