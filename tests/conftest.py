"""The test process set up as the ``cps`` executable sets itself up (one BLAS thread,
numba's cache in the folder named after the runtime's sources), before any test module
imports numpy or numba; subprocesses inherit it."""

from cpsrecipe.runtime.process import configure

configure()
