"""argparse types and the progress lines shared by every console script, the vehicle's and the ground
station's."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable


def progress_printer(stream=None) -> Callable[[str], None]:
    """``progress(message)``: one line on ``stream`` (default stderr) stamped with the seconds since now."""
    start = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - start:6.1f} s] {message}", file=stream or sys.stderr, flush=True)

    return progress


class HelpOnErrorParser(argparse.ArgumentParser):
    """An ArgumentParser that answers a wrong command line with the whole ``--help`` before the error.

    A container's entry point is run with whatever follows the image's name (``docker run IMAGE --bogus``):
    the user sees every option there, not only a usage line. Exit status 2, as argparse's.
    """

    def error(self, message: str):
        self.print_help(sys.stderr)
        self.exit(2, f"\n{self.prog}: error: {message}\n")


def _checked(text: str, convert: type, noun: str, ok: Callable[[float], bool], rule: str):
    """``convert(text)`` if it parses (else "not <noun>") and ``ok`` holds (else "must be <rule>")."""
    try:
        value = convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not {noun}: {text!r}") from None
    if not ok(value):
        raise argparse.ArgumentTypeError(f"must be {rule}, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a positive finite number (shared by every console script)."""
    return _checked(text, float, "a number", lambda v: v > 0 and v != float("inf"), "a positive finite number")


def whole_number(text: str) -> int:
    """argparse type: an integer >= 0."""
    return _checked(text, int, "an integer", lambda v: v >= 0, ">= 0")


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    return _checked(text, float, "a number", lambda v: v >= 0 and v != float("inf"), "a finite number >= 0")


def port_number(text: str) -> int:
    """argparse type: a TCP/UDP port, 1..65535."""
    value = whole_number(text)
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be a port number 1..65535, got {text!r}")
    return value


def stop_on_signals(stop, name: str) -> None:
    """SIGINT and SIGTERM set the ``threading.Event`` ``stop``; a second one exits at once (``name`` says who).

    The event is set from a thread of its own, never in the handler: ``Event.set()`` there deadlocks when
    the signal lands while the main thread holds the event's lock inside its own ``stop.wait()`` (a
    `bicopter-gcs view` replay hung for good on a SIGTERM that way). Does nothing off the main thread.
    """
    import os
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return

    def on_signal(signum, _frame) -> None:
        if stop.is_set():  # is_set takes no lock
            print(f"{name}: {signal.Signals(signum).name} again: exiting now", file=sys.stderr, flush=True)
            os._exit(128 + signum)
        threading.Thread(target=stop.set, name="stop-on-signal", daemon=True).start()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
