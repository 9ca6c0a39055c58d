"""Imported once by the fork server that ``--workers`` forks its processes from
(``parallel.PRELOAD``): the simulator, the store and numba's compiler, which
initialises itself at the first call of any compiled function (0.26 s).  Every
worker then starts warm; only its loop's cached machine code is left to load."""

from ... import trials  # noqa: F401  (the pydantic models a task is parsed into)
from .. import parallel, runner  # noqa: F401  (the supervisor, the store, h5py, hdf5plugin)
from ..kernel import linear_map
from . import backend  # noqa: F401  (numba, the plant, the flow models)

linear_map(0.0, 0.0, 1.0, 0.0, 1.0)
