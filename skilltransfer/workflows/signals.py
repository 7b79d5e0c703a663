"""Turning Ctrl-C and `kill` into a clean stop: a training run saves what it has, then exits."""

from __future__ import annotations

import signal
import threading
from types import FrameType
from typing import Any

_NAMES: dict[int, str] = {int(signal.SIGINT): "SIGINT", int(signal.SIGTERM): "SIGTERM"}


class Stopped(Exception):
    """Raised at a consistent point (between steps or evaluation episodes) once a stop signal
    was received; the run saves what it has there."""


class StopSignals:
    """While active, the first SIGINT or SIGTERM only sets `received` (the signal's name).

    The training loop checks it once per step, evaluations once per episode (`check`), and
    stop there, at a consistent point; a second
    signal raises KeyboardInterrupt at once, for a user who will not wait for the save. Outside
    the main thread (where handlers cannot be installed) signals keep their usual effect.
    """

    def __init__(self) -> None:
        self.received: str | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for number in _NAMES:
                self._previous[number] = signal.signal(number, self._handle)
        return self

    def __exit__(self, *exc_info: object) -> None:
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        self._previous.clear()

    def check(self) -> None:
        """Raise Stopped if a stop signal arrived: long loops call this between items."""
        if self.received is not None:
            raise Stopped(self.received)

    def _handle(self, number: int, frame: FrameType | None) -> None:
        if self.received is not None:
            raise KeyboardInterrupt
        self.received = _NAMES.get(number, f"signal {number}")
