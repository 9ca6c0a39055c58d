"""The ``cps`` executable.  It sets the process up first (``runtime.process.configure``:
before numpy and numba load); for a local parallel sweep (``cps run ... --workers N``)
it starts the workers' fork server (``runtime.forkserver``) before anything else
is imported -- the CLI's own imports take 0.2 s -- then runs the CLI."""

from __future__ import annotations

import sys


def _option(args: list[str], name: str) -> str | None:
    """The value of the last ``NAME VALUE`` or ``NAME=VALUE`` in ``args``, or None."""
    value = None
    for i, a in enumerate(args):
        if a == name and i + 1 < len(args):
            value = args[i + 1]
        elif a.startswith(name + "="):
            value = a.split("=", 1)[1]
    return value


def local_sweep(args: list[str]) -> bool:
    """Does this command line ask for ``cps run`` on more than one local worker?  (A guess
    made before parsing: a wrong one only starts a fork server that is never used.)"""
    from .runtime.capabilities import BUILTIN

    if not args or args[0] != "run" or _option(args, "--scheduler") is not None:
        return False
    can = BUILTIN.get(_option(args, "--backend") or "sim")
    if can is None or not can.parallel_safe:
        return False
    workers = _option(args, "--workers")
    return workers is not None and workers.isdigit() and int(workers) > 1


def main() -> None:
    from .runtime.process import configure

    configure()  # the workers' fork server inherits it
    if local_sweep(sys.argv[1:]):
        from .runtime import forkserver

        forkserver.start()
    from .cli import main as cli_main

    cli_main()


if __name__ == "__main__":
    main()
