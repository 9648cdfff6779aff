"""The logs on disk, as the vehicle's log list shows them: every ``.ulg`` under the log directory.

PX4's log handler numbers the logs of ``<log dir>/<date>/<time>.ulg`` in the order it finds them, from 0;
here the order is the paths' (dates, then times: the order they were flown), so that a log keeps its
number until one is erased. A log still being written (``*.ulg.tmp``) is not listed.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class LogEntry:
    """One log file: where, how big [bytes], when it was last written [s since 1970, UTC]."""

    path: Path
    size: int
    time_utc: int


class LogStore:
    """The logs under ``root`` (the flight logger's directory)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def entries(self) -> list[LogEntry]:
        """Every complete log, in the order of their paths (the log list's ids are the indices)."""
        out = []
        if not self.root.is_dir():
            return out
        for path in sorted(self.root.glob("*/*.ulg")):
            try:
                stat = path.stat()
            except OSError:  # erased meanwhile
                continue
            out.append(LogEntry(path, stat.st_size, int(stat.st_mtime)))
        return out

    def erase_all(self) -> int:
        """Remove every complete log (and the date directories left empty); returns how many were removed."""
        removed = 0
        for entry in self.entries():
            with contextlib.suppress(OSError):
                entry.path.unlink()
                removed += 1
        for day in self.root.glob("*"):
            if day.is_dir():
                with contextlib.suppress(OSError):
                    day.rmdir()  # only if empty
        return removed
