"""Process-wide settings for a long run: ``cps run``, ``cps check --preflight``
and the fork server of ``--workers`` call :func:`settle_for_run` once start-up
is over.  Measured on passive-pitch-validation on one core (benchmarks/run.py):
5.45 s -> 5.0 s; peak memory 275 -> 287 MB (glibc now keeps what a trial frees)."""

from __future__ import annotations

import gc
import platform

#: glibc ``mallopt`` parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3


def settle_for_run() -> None:
    """1. ``gc.freeze()``: the ~10^6 objects made while starting (numba's, pydantic's,
    pint's, the compiled trial list) move to a permanent generation, so the cyclic
    collector stops walking them at every full collection (0.25 s of the run above);
    before a fork it also keeps the workers from copying those pages.
    2. glibc keeps the memory a trial frees (``M_TRIM_THRESHOLD``) and serves blocks
    up to 256 MB from its heap rather than fresh mappings (``M_MMAP_THRESHOLD``): each
    trial's arrays (a few 10 MB) reuse the last trial's pages instead of faulting in
    new zeroed ones (0.15 s).  Elsewhere than glibc only the first applies."""
    gc.collect()
    gc.freeze()
    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
        try:
            import ctypes

            mallopt = ctypes.CDLL(None).mallopt
        except (OSError, AttributeError):  # pragma: no cover
            return
        mallopt(_M_TRIM_THRESHOLD, 1 << 30)
        mallopt(_M_MMAP_THRESHOLD, 256 << 20)
