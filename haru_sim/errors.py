"""Typed errors. Every user-facing failure names the file (or option) and the problem."""

from __future__ import annotations

from pathlib import Path


class HaruSimError(Exception):
    """Base class of the errors the CLI reports in one line instead of a traceback."""


class ConfigError(HaruSimError, ValueError):
    """An unknown option, preset or parameter, or a value out of range."""


class RecordingError(HaruSimError, ValueError):
    """A recording or annotation file that cannot be used as it is."""

    def __init__(self, path: str | Path | None, problem: str):
        self.path = None if path is None else Path(path)
        self.problem = problem
        where = f"{self.path}: " if self.path is not None else ""
        super().__init__(f"{where}{problem}")
