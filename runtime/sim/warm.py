"""Imported once by the fork server that ``--workers`` forks its processes from
(``parallel.PRELOAD``): the simulator, the store, the trial models.  Every worker
then starts with them imported.  It ends with ``process.settle_for_run``, which the
forked workers inherit."""

from ... import trials  # noqa: F401  (the pydantic models a task is parsed into)
from .. import parallel, runner  # noqa: F401  (the supervisor, the store, h5py, hdf5plugin)
from ..process import settle_for_run
from . import backend  # noqa: F401  (numba, the plant, the flow models)

settle_for_run()
