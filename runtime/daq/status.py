"""Fault codes of the daq backend (50-59; the kernel's are below and from 60) and their text.

``describe(status, detail)`` gives the ``exit_reason`` text for a code with the
detail of this occurrence (the DAQmx error text, the stalled time, the trigger
port...), which travels with the fault as ``Segment.detail``.
``runtime/supervisor.py: describe_status`` calls it for codes it does not know.
"""

from __future__ import annotations

from typing import Optional

DAQ_ERROR = 50        # a DAQmx (or emulated hardware) error during a step
DAQ_TIMEOUT = 51      # the hardware-paced read did not complete in time
LOOP_STALL = 52       # the watchdog saw no step for longer than its timeout
LATE_STEPS = 53       # more than N consecutive late steps
BRAKE_FAULT = 54      # Z commanded to move while its brake is engaged
TRIGGER_FAULT = 55    # the PIV trigger could not be fired, was not acknowledged or vanished
COUNTER_FAULT = 56    # an axis's pulse-frequency write failed or was not applied

TEXT = {
    DAQ_ERROR: "DAQ error",
    DAQ_TIMEOUT: "DAQ read timed out",
    LOOP_STALL: "control loop stalled (watchdog stopped the outputs)",
    LATE_STEPS: "too many consecutive late control steps",
    BRAKE_FAULT: "Z commanded to move while its brake is engaged",
    TRIGGER_FAULT: "PIV trigger fault",
    COUNTER_FAULT: "axis command fault",
}

def describe(status: int, detail: str = "") -> Optional[str]:
    """The exit_reason text of a daq fault code with this occurrence's ``detail`` (the
    segment's own), or None for codes that are not ours."""
    base = TEXT.get(int(status))
    if base is None:
        return None
    detail = " ".join(str(detail).split())
    return f"{base}: {detail}" if detail else base
