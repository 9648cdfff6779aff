"""Child processes the tools start (a vehicle for a benchmark or a sweep's --verify): stopping them cleanly."""

from __future__ import annotations

import subprocess


def stop(process: subprocess.Popen, timeout_s: float = 15.0) -> int:
    """Ask ``process`` to end (SIGTERM), give it ``timeout_s``, then kill it; always reap it (no zombie).

    Returns its exit code.
    """
    if process.poll() is None:
        process.terminate()
        try:
            return process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
    return process.wait()
