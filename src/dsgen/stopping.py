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


_noted: list[str] = []
"""The stop signals that arrived, kept: a library's `except BaseException` around an import
(trimesh has several) swallows the exception, never the note."""


def _raise(signum, frame) -> None:
    name = signal.Signals(signum).name
    _noted.append(name)
    raise Stopped(name)


def install(interrupt: bool = False) -> None:
    """SIGTERM (with `interrupt`, SIGINT too, unless it was ignored when the process started,
    as for a background job of a script) raises Stopped in the main thread and is noted for
    `check` (a no-op outside the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGTERM, _raise)
    if interrupt and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _raise)


def noted() -> str | None:
    """The first stop signal that arrived in this process, or None."""
    return _noted[0] if _noted else None


def check() -> None:
    """Raise Stopped if a stop signal arrived, even one whose exception something swallowed:
    every whole-file write (`atomic_write`: manifests, configs, markers, merged shards) and the
    end of every command call it, so a swallowed stop is honoured before more is written. A
    shard's samples in flight are not checked: a stop lets the sample being encoded finish."""
    if _noted:
        raise Stopped(_noted[0])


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
