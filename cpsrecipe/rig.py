"""The rig: the mechanical envelope and wiring every recipe is checked against.

Loaded from ``recipes/rigs/*.yaml``; nothing the compiler checks comes from
constants in code.  Values are SI (angles in radians) once validated.
Paper section 2 and Table 1 give the numbers for the ISU four-axis rig.
"""

from __future__ import annotations

from typing import Literal, Optional

import numpy as np
from pydantic import Field, field_validator, model_validator

from .fields import (must_be_positive, non_negative_fields, positive_fields, PositiveInt, Quantity,
                     Strict)
from .units import (ACCELERATION, ANGLE, ANGULAR_ACCELERATION, ANGULAR_RATE, FREQUENCY,
                    INERTIA, LENGTH, MASS, RATIO, SPEED, TIME, VOLTAGE)

AXES = ("X", "Y", "Z", "theta")
LOAD_CHANNELS = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


class CommandMap(Strict):
    """Position -> servo pulse frequency, linear over ``position`` (section 2.4).

    ClearPath drives in pulse-frequency mode read the target position from the
    frequency of the DAQ's counter output, e.g. X: 1-6 kHz over its travel.
    """

    position: tuple[float, float]
    frequency: tuple[Quantity(FREQUENCY), Quantity(FREQUENCY)]

    @model_validator(mode="after")
    def _ordered(self):
        if not (self.position[0] < self.position[1]):
            raise ValueError("command.position must be [low, high] with low < high")
        if not (0 < self.frequency[0] < self.frequency[1]):
            raise ValueError("command.frequency must be [low, high] with 0 < low < high")
        return self

    def frequency_of(self, position):
        """Pulse frequency [Hz] commanding ``position`` (not clamped)."""
        (p0, p1), (f0, f1) = self.position, self.frequency
        return f0 + (np.asarray(position) - p0) * (f1 - f0) / (p1 - p0)

    def position_of(self, frequency):
        """Inverse of :meth:`frequency_of`."""
        (p0, p1), (f0, f1) = self.position, self.frequency
        return p0 + (np.asarray(frequency) - f0) * (p1 - p0) / (f1 - f0)


class Transmission(Strict):
    lead: Optional[Quantity(LENGTH)] = Field(None, description="travel per motor revolution")
    gearbox: float = Field(1.0, gt=0, description="reduction ratio (10 for 10:1)")


class Encoder(Strict):
    counts_per_rev: PositiveInt


class Servo(Strict):
    """Servo-loop model used by the simulator: second order, after the lag."""

    bandwidth: Quantity(FREQUENCY) = 40.0
    damping_ratio: float = Field(0.7, gt=0)

    _positive = positive_fields("bandwidth")


class _AxisCommon(Strict):
    home: float = 0.0
    transmission: Transmission = Transmission()
    encoder: Optional[Encoder] = None
    brake: bool = False
    servo: Servo = Servo()

    @property
    def rotary(self) -> bool:
        return self.kind == "rotary"

    @property
    def continuous(self) -> bool:
        return self.travel is None

    _positive = positive_fields("max_speed", "max_acceleration", "physical_mass", check_fields=False)

    @field_validator("following_error", check_fields=False)
    @classmethod
    def _positive_following_error(cls, v):
        return v if v is None else must_be_positive(v)

    @field_validator("travel", check_fields=False)
    @classmethod
    def _ordered_travel(cls, v):
        if v is not None and not v[0] < v[1]:
            raise ValueError("travel must be [low, high] with low < high")
        return v

    @model_validator(mode="after")
    def _home_inside(self):
        if self.travel is not None and not self.travel[0] <= self.home <= self.travel[1]:
            raise ValueError("home is outside its travel")
        return self

    def within_travel(self, x) -> np.ndarray:
        if self.travel is None:
            return np.ones_like(np.asarray(x), dtype=bool)
        lo, hi = self.travel
        x = np.asarray(x)
        return (x >= lo) & (x <= hi)

    def clamp(self, x):
        if self.travel is None:
            return x
        return np.clip(x, *self.travel)


FOLLOWING_ERROR_DOC = (
    "largest |measured - command| the controller accepts on an axis with a measured "
    "position (theta's encoder on the rig; every axis in the simulator), the command "
    "taken the rig's lag earlier (x - v lag + a lag^2/2), so normal motion leaves only the "
    "servo's residual; beyond it the trial faults with a safe stop (none: not checked)")


class LinearAxis(_AxisCommon):
    kind: Literal["linear"] = "linear"
    travel: tuple[Quantity(LENGTH), Quantity(LENGTH)]
    home: Quantity(LENGTH) = 0.0
    max_speed: Quantity(SPEED)
    max_acceleration: Quantity(ACCELERATION)
    physical_mass: Quantity(MASS) = Field(description="moving mass below the F/T sensor: "
                                          "the lower bound of a passive axis's mass")
    command: "LinearCommandMap"
    following_error: Optional[Quantity(LENGTH)] = Field(None, description=FOLLOWING_ERROR_DOC)


class RotaryAxis(_AxisCommon):
    kind: Literal["rotary"] = "rotary"
    travel: Optional[tuple[Quantity(ANGLE), Quantity(ANGLE)]] = None  # None: continuous
    home: Quantity(ANGLE) = 0.0
    max_speed: Quantity(ANGULAR_RATE)
    max_acceleration: Quantity(ANGULAR_ACCELERATION)
    physical_mass: Quantity(INERTIA) = Field(description="rotating inertia below the F/T "
                                             "sensor: the lower bound of a passive inertia")
    command: "RotaryCommandMap"
    following_error: Optional[Quantity(ANGLE)] = Field(None, description=FOLLOWING_ERROR_DOC)


class LinearCommandMap(CommandMap):
    position: tuple[Quantity(LENGTH), Quantity(LENGTH)]


class RotaryCommandMap(CommandMap):
    position: tuple[Quantity(ANGLE), Quantity(ANGLE)]


LinearAxis.model_rebuild()
RotaryAxis.model_rebuild()
Axis = LinearAxis | RotaryAxis


class FTSensor(Strict):
    """ATI six-axis force/torque sensor (Mini40, section 2.1): FT = U (V - V_bias)."""

    model: str = "ATI Mini40"
    channels: tuple[str, ...] = LOAD_CHANNELS
    rate: Quantity(FREQUENCY) = 4000.0
    range: Quantity(VOLTAGE) = 10.0
    resolution_bits: PositiveInt = 16
    calibration: Optional[list[list[float]]] = Field(
        None, description="6x6 matrix, volts -> N and N m (rows Fx..Mz)")
    calibration_file: Optional[str] = Field(None, description="ATI .cal file, relative to the rig file")
    noise: Quantity(VOLTAGE) = Field(0.002, description="RMS voltage noise (simulator)")
    bias: list[float] = Field([0.0] * 6, description="no-load offset volts (simulator)")

    _positive = positive_fields("rate", "range")

    _non_negative = non_negative_fields("noise")

    @field_validator("calibration_file")
    @classmethod
    def _inside_rig_folder(cls, v):
        # read at run time, relative to the rig file: it must not leave the rig's folder
        if v is not None:
            parts = v.replace("\\", "/").split("/")
            if not v or v.startswith(("/", "~")) or ".." in parts or ":" in parts[0]:
                raise ValueError(f"calibration_file must be a path inside the rig's folder "
                                 f"(e.g. FT12345.cal), got {v!r}")
        return v

    @field_validator("channels")
    @classmethod
    def _channels(cls, v):
        if tuple(v) != LOAD_CHANNELS:
            raise ValueError(f"channels must be {list(LOAD_CHANNELS)}")
        return tuple(v)

    @field_validator("calibration")
    @classmethod
    def _matrix(cls, v):
        if v is None:
            return v
        arr = np.asarray(v, dtype=float)
        if arr.shape != (6, 6) or not np.all(np.isfinite(arr)):
            raise ValueError("calibration must be a 6x6 matrix of finite numbers")
        if abs(np.linalg.det(arr)) < 1e-12:
            raise ValueError("calibration matrix is singular")
        return v

    @model_validator(mode="after")
    def _one_calibration(self):
        if (self.calibration is None) == (self.calibration_file is None):
            raise ValueError("give exactly one of calibration (matrix) or calibration_file")
        return self


class Tunnel(Strict):
    max_speed: Quantity(SPEED) = 1.0
    test_section: tuple[Quantity(LENGTH), Quantity(LENGTH), Quantity(LENGTH)] = (3.0, 1.0, 0.5)

    _positive = positive_fields("max_speed")

    @field_validator("test_section")
    @classmethod
    def _positive_sizes(cls, v):
        if not all(x > 0 for x in v):
            raise ValueError(f"sizes must be positive (got {list(v)})")
        return v


class Wiring(Strict):
    """Which DAQ resource carries each signal (daq backend)."""

    device: str = "Dev1"
    product: str = "PCIe-6363"
    ft: list[str] = ["ai0", "ai1", "ai2", "ai3", "ai4", "ai5"]
    ft_terminal: Literal["differential", "rse", "nrse"] = "differential"
    commands: dict[str, str] = {"X": "ctr0", "Y": "ctr1", "Z": "freqout", "theta": "ctr2"}
    encoders: dict[str, str] = {"theta": "ctr3"}
    brake: str = "port0/line0"
    trigger_port: str = "/dev/ttyACM0"


class Limits(Strict):
    """Compiler guards that are properties of the lab, not of physics."""

    max_trials: PositiveInt = 100_000
    max_trial_duration: Quantity(TIME) = 4 * 3600.0
    passive_max_omega_dt: float = Field(0.2, gt=0, description="omega_n * dt bound for the "
                                        "passive integrator at the control rate")

    _positive = positive_fields("max_trial_duration")


class Rig(Strict):
    rig: str = Field(description="rig name")
    description: str = ""
    control_rate: Quantity(FREQUENCY) = 1000.0
    lag: Quantity(TIME) = Field(0.011, description="measured end-to-end lag (Fig. 5)")
    axes: dict[Literal["X", "Y", "Z", "theta"], Axis]
    ft_sensor: FTSensor
    tunnel: Tunnel = Tunnel()
    wiring: Wiring = Wiring()
    limits: Limits = Limits()

    _positive = positive_fields("control_rate")

    _non_negative = non_negative_fields("lag")

    @field_validator("ft_sensor")
    @classmethod
    def _fast_enough(cls, v, info):
        rate = info.data.get("control_rate")
        if rate is not None and rate > v.rate:
            raise ValueError("control_rate must not exceed ft_sensor.rate")
        return v

    @field_validator("axes")
    @classmethod
    def _all_axes(cls, v):
        missing = [a for a in AXES if a not in v]
        if missing:
            raise ValueError(f"axes {missing} are missing (the rig has X, Y, Z and theta)")
        return {a: v[a] for a in AXES}

    @model_validator(mode="after")
    def _consistent(self):
        for name, axis in self.axes.items():
            if axis.travel is not None:
                lo, hi = axis.travel
                if not lo < hi:
                    raise ValueError(f"axes.{name}.travel must be [low, high] with low < high")
                if not lo <= axis.home <= hi:
                    raise ValueError(f"axes.{name}.home is outside its travel")
        if self.control_rate > self.ft_sensor.rate:
            raise ValueError("control_rate must not exceed ft_sensor.rate")
        return self

    @property
    def dt(self) -> float:
        return 1.0 / self.control_rate

    def calibration_matrix(self) -> np.ndarray:
        if self.ft_sensor.calibration is None:
            raise ValueError("the rig names a calibration_file; load it with "
                             "cpsrecipe.runtime.calibration")
        return np.asarray(self.ft_sensor.calibration, dtype=float)


def payload_mass(rig: Rig, axis: str) -> float:
    """The physical mass (X/Y/Z, kg) or inertia (theta, kg m^2) an axis carries below
    the F/T sensor: the m_physical of eq. 1, which the sensor sees as -m_physical a.

    The one place every consumer (kernel plan, envelope, stability, simulator) reads it;
    today the rig file's ``axes.<A>.physical_mass``."""
    return float(rig.axes[axis].physical_mass)
