"""The arrays of a flight, whatever log they were read from: a :class:`FlightLog` of :class:`Series` on the
vehicle's clock (:mod:`gcs_tools.logs.flightlog` reads a .tlog into one, :mod:`gcs_tools.logs.ulog_reader` a
vehicle's .ulg)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sitl.contract.geodesy import Home
from sitl.contract.mission_items import MissionItem
from sitl.contract.modes import mode_name

AFTER_S = 1e-6


class FlightLogError(Exception):
    """A log that holds no flight to score or plot."""


@dataclass
class Series:
    """Samples on the vehicle clock: ``t_s`` (n,) and ``values`` (n, len(columns))."""

    columns: tuple[str, ...]
    t_s: np.ndarray
    values: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.columns.index(name)]

    def window(self, start_s: float, end_s: float) -> Series:
        """The samples with start_s <= t < end_s."""
        keep = (self.t_s >= start_s) & (self.t_s < end_s)
        return Series(self.columns, self.t_s[keep], self.values[keep])

    def hermite(self, t_s: np.ndarray, values: tuple[str, ...], rates: tuple[str, ...]) -> np.ndarray:
        """``values`` at the times ``t_s`` by cubic Hermite interpolation with their ``rates`` (a position with its
        velocity; SciPy's ``CubicHermiteSpline``), (len(t_s), len(values)); NaN outside the samples. Accurate to
        the fourth order in the sample spacing, where a linear one would cut the corners of a circle and a hold
        would lag by up to a sample: what a state at one instant is compared with when the other stream is
        stamped a tick apart."""
        from scipy.interpolate import CubicHermiteSpline

        t_s = np.asarray(t_s, float)
        out = np.full((len(t_s), len(values)), np.nan)
        times, first = np.unique(self.t_s, return_index=True)  # a repeated stamp: its first sample
        if len(times) < 2:
            return out
        y = np.column_stack([self.column(v)[first] for v in values])
        dy = np.column_stack([self.column(r)[first] for r in rates])
        inside = (t_s >= times[0]) & (t_s <= times[-1])
        out[inside] = CubicHermiteSpline(times, y, dy, axis=0)(t_s[inside])
        return out

    def at(self, t_s: np.ndarray, slack_s: float = 0.0015) -> np.ndarray:
        """The latest sample at or before each time (zero-order hold); NaN before the first."""
        index = np.searchsorted(self.t_s, np.asarray(t_s) + slack_s, side="right") - 1
        out = self.values[np.clip(index, 0, None)].astype(float)
        out[index < 0] = np.nan
        return out


COLUMNS = {
    "reference": ("x", "y", "z", "vx", "vy", "vz", "yaw"),
    "estimate": ("x", "y", "z", "vx", "vy", "vz"),
    "attitude": ("roll", "pitch", "yaw", "p", "q", "r"),
    "truth": ("x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw", "p", "q", "r"),
    "inputs": ("u1", "u2", "u3", "u4", "u1_cmd", "u2_cmd", "u3_cmd", "u4_cmd", "saturation"),
    "setpoints": ("x", "y", "z"),
    "modes": ("custom_mode", "armed"),
    "landed": ("landed_state",),
    "wind": ("n", "e", "d", "var_horiz", "var_vert"),
    "battery": ("voltage_v", "current_a", "used_mah", "remaining"),
}


@dataclass
class FlightLog:
    """The arrays of one flight (see the module docstring); each series is also an attribute
    (``flight.truth``, ``flight.reference``, ...)."""

    path: Path
    sysid: int
    series: dict[str, Series]
    home: Home | None
    mission: list[MissionItem]
    statustexts: list[tuple[float, str]]
    record: dict | None
    truncated_at: int | None
    notes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.path.name.removesuffix(".tlog").removesuffix(".ulg")

    def __getattr__(self, name: str) -> Series:
        series = self.__dict__.get("series", {})
        if name in series:
            return series[name]
        raise AttributeError(name)

    @property
    def flown(self) -> Series:
        """Where the vehicle was: the truth if the log has it, else the estimate."""
        return self.truth if len(self.truth) else self.estimate

    def armed_span(self) -> tuple[float, float] | None:
        armed = self.modes.column("armed") > 0
        if not armed.any():
            return None
        t = self.modes.t_s[armed]
        return float(t[0]), float(t[-1])

    def mode_spans(self, names: set[str]) -> list[tuple[float, float]]:
        """Time spans during which the vehicle was armed in one of the PX4 modes ``names``.

        A heartbeat carries the time of the last timed message before it: the samples of that time were
        made before the change, so a span covers the times just after its heartbeats' stamps.
        """
        spans = []
        start = None
        for t, (custom, armed) in zip(self.modes.t_s, self.modes.values, strict=True):
            inside = armed > 0 and mode_name(int(custom)) in names
            if inside and start is None:
                start = t + AFTER_S
            elif not inside and start is not None:
                spans.append((float(start), float(t + AFTER_S)))
                start = None
        if start is not None:
            spans.append((float(start), float(self.modes.t_s[-1] + AFTER_S)))
        return spans
