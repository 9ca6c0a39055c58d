"""Imported once by the fork server that ``--workers`` forks its processes from
(``forkserver.PRELOAD``): the simulator, the store, the trial models, and numba's
compiler, which initialises itself at the first call of any compiled function
(0.26 s).  Every worker then starts with all of it; only its loop's cached
machine code is left to load.  It ends with ``process.settle_for_run``, which
the forked workers inherit."""

from ... import trials  # noqa: F401  (the pydantic models a task is parsed into)
from .. import parallel, runner  # noqa: F401  (the supervisor, the store, h5py, hdf5plugin)
from ..kernel import linear_map
from ..process import settle_for_run
from . import backend  # noqa: F401  (numba, the plant, the flow models)

linear_map(0.0, 0.0, 1.0, 0.0, 1.0)
settle_for_run()
