"""Backends: what the supervisor drives.  Chosen by name through a registry.

A backend executes a :class:`StepPlan` from the rig's current state with the
shared :class:`Controller` and returns what was recorded.  ``sim`` runs a
physical simulation faster than real time; ``daq`` drives NI hardware (or an
emulated rig at the same I/O level).  Only the I/O and the clock differ; what
each can do is declared in its :class:`Capabilities` (``runtime/capabilities.py``),
which the registry knows without importing the backend.
"""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING, Callable, ClassVar, Optional, Protocol, runtime_checkable

from ..errors import InputError, close_matches
from .capabilities import BUILTIN, Capabilities
from .segment import RECORDED, Segment, SegmentKind  # noqa: F401 (re-exported)

if TYPE_CHECKING:
    import numpy as np

    from ..rig import Rig
    from ..trials import Trial
    from .plan import StepPlan


@runtime_checkable
class Backend(Protocol):
    """What the supervisor (``runtime/supervisor.py``) calls on a backend."""

    name: str
    device: str
    capabilities: ClassVar[Capabilities]

    def home(self) -> None:
        """HOMING: every axis at its home position, the Z brake engaged."""

    def calibrate(self, seconds: float) -> np.ndarray:
        """CALIBRATE: tare the F/T sensor over a no-load window; the bias volts."""

    def prepare(self, trial: Trial, *, in_flow: bool = True) -> None:
        """The flow and test article of the next trial (``in_flow=False``: still water)."""

    def positions(self) -> np.ndarray:
        """The axes' commanded positions now (m, rad)."""

    def seat(self, positions: np.ndarray) -> None:
        """HOLD: at rest at ``positions``; the controller starts from there."""

    def run(self, plan: StepPlan, *, record: bool, trial_seed: int = 0,
            stop: Optional[Callable[[], bool]] = None,
            kind: Optional[SegmentKind] = None) -> Segment:
        """Execute ``plan``; ``kind`` defaults to ``running`` if recording, else ``move``
        (``calibrate`` also records the raw volts the tare needs)."""

    def controller_state(self) -> np.ndarray:
        """The controller's per-axis state after the last step (a fault's description)."""

    def safe_stop(self, reason: str) -> None:
        """Bring every axis to rest, hold it, engage the Z brake.  Never raises."""

    def set_brake(self, engaged: bool) -> None:
        """Engage or release the Z brake."""

    def clock(self) -> float:
        """The backend's clock (s): simulated time, or the wall clock on the rig."""

    def close(self) -> None:
        """Stop safely and release the backend's resources."""


BackendFactory = Callable[..., Backend]
_REGISTRY: dict[str, tuple[Callable[[], BackendFactory], Capabilities]] = {}


def register(name: str, loader: Callable[[], BackendFactory], capabilities: Capabilities) -> None:
    """Register a backend by name; ``loader`` imports it lazily, ``capabilities`` are the
    ones its class declares."""
    _REGISTRY[name] = (loader, capabilities)


def _unknown(name: str) -> InputError:
    return InputError(f"unknown backend {name!r}" + close_matches(name, _REGISTRY),
                      key="--backend")


def get_backend(name: str) -> BackendFactory:
    if name not in _REGISTRY:
        raise _unknown(name)
    return _REGISTRY[name][0]()


def capabilities(name: str) -> Capabilities:
    """What backend ``name`` can do, without importing it (InputError for an unknown name)."""
    if name not in _REGISTRY:
        raise _unknown(name)
    return _REGISTRY[name][1]


def backend_names() -> list[str]:
    return sorted(_REGISTRY)


def _sim():
    from .sim.backend import SimBackend

    return SimBackend


def _daq():
    from .daq.backend import DaqBackend

    return DaqBackend


register("sim", _sim, BUILTIN["sim"])
register("daq", _daq, BUILTIN["daq"])


def make_backend(name: str, rig: Rig, rig_dir, **options) -> Backend:
    """Backend ``name`` for ``rig``; an option its constructor does not take is an error
    naming the options it does take."""
    factory = get_backend(name)
    params = inspect.signature(factory).parameters
    if not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        takes = [p for p, q in params.items() if q.kind is q.KEYWORD_ONLY]
        for key in options:
            if key not in takes:
                raise TypeError(f"the {name} backend has no option {key!r} "
                                f"(its options: {', '.join(takes)})")
    return factory(rig, rig_dir, **options)
