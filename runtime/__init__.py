"""Execution: the supervisor, the shared controller kernel, backends and the store.

Installed as ``cpsrecipe.runtime`` (the repository's ``runtime/`` folder).
Importing it changes nothing in the process: the settings a run needs (one BLAS
thread, numba's cache folder) are made by :func:`cpsrecipe.runtime.process.configure`,
which the ``cps`` executable calls first.
"""
