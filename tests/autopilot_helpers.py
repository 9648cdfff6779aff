"""Drive an Autopilot in sim time from the tests."""

from sitl.autopilot.navigator import Autopilot


def run_for(ap: Autopilot, seconds: float) -> None:
    for _ in range(round(seconds / ap.vehicle.dt_s)):
        ap.tick()


def run_until(ap: Autopilot, condition, timeout_s: float) -> bool:
    """Tick until ``condition()`` holds; False if it never did within ``timeout_s`` of sim time."""
    for _ in range(round(timeout_s / ap.vehicle.dt_s)):
        ap.tick()
        if condition():
            return True
    return False
