"""Stopping long work cleanly: SIGTERM (Slurm preemption, a spot instance taken back, `kill`)
becomes an exception in the main thread, as SIGINT (Ctrl-C) is a KeyboardInterrupt, so that
writers leave every file resumable and the command says how to resume."""

from __future__ import annotations

import signal
import threading

EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}


class Stopped(BaseException):
    """A stop signal arrived (a BaseException, as KeyboardInterrupt: no `except Exception`
    swallows it)."""

    def __init__(self, name: str = "SIGTERM"):
        super().__init__(name)
        self.name = name


class Interrupted(Exception):
    """Long work stopped by a signal after saving what it had: `summary` says how far it got."""

    def __init__(self, name: str, summary: str):
        super().__init__(summary)
        self.name, self.summary = name, summary

    @property
    def code(self) -> int:
        return EXIT_CODES.get(self.name, 130)


def signal_name(e: BaseException) -> str:
    """SIGINT for a KeyboardInterrupt, the signal of a Stopped."""
    return e.name if isinstance(e, Stopped) else "SIGINT"


def _raise(signum, frame) -> None:
    raise Stopped(signal.Signals(signum).name)


def install() -> None:
    """SIGTERM raises Stopped in the main thread (a no-op outside it)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _raise)


class Requests:
    """Within: SIGINT and SIGTERM only note their name in `.name` (no exception), for a loop
    that stops between two steps, where its state is whole (an optimiser step half done must
    not be saved)."""

    def __init__(self):
        self.name: str | None = None
        self._previous = {}

    def _note(self, signum, frame) -> None:
        self.name = signal.Signals(signum).name

    def __enter__(self) -> Requests:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._previous[sig] = signal.signal(sig, self._note)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
