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
        print(f"dsgen: interrupted ({e.name})", file=sys.stderr)
        sys.exit(stopping.EXIT_CODES[e.name])
