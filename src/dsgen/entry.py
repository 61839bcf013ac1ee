"""The `dsgen` command: stop signals are honoured from its first instant, before the CLI's
imports (a second of them), so a signal at any moment stops cleanly with its usual exit code."""

from __future__ import annotations

import sys

from dsgen import stopping


def main() -> None:
    stopping.install(interrupt=True)  # Ctrl-C and SIGTERM both raise Stopped, and are noted
    try:
        from dsgen.cli import app

        app()
    except stopping.Stopped as e:
        stopped(e.name)
    except Exception:
        # A stop raised inside code that wraps what it raises (Python turns an exception in a
        # descriptor's __set_name__, as a dataclass field's during class creation, into a
        # RuntimeError) is still the stop: the note says so.
        name = stopping.noted()
        if name is None:
            raise
        stopped(name)


def stopped(name: str) -> None:
    print(f"dsgen: interrupted ({name})", file=sys.stderr)
    sys.exit(stopping.EXIT_CODES[name])
