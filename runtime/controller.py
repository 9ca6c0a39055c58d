"""The controller's state between steps, shared by every backend.

:class:`Controller` owns the calibration, the bias found in CALIBRATE, the
per-axis controller state and the filter state; HOLD initialises it from the
measured positions (paper section 2.2: passive models start from the measured
state, active axes at their start phase, no displacement jump).
"""

from __future__ import annotations

import numpy as np

from . import kernel as K
from .plan import MAX_SECTIONS, StepPlan


class Controller:
    def __init__(self, calib: np.ndarray, range_volts: float):
        self.calib = np.ascontiguousarray(calib, dtype=float)
        self.range_volts = float(range_volts)
        self.bias = np.zeros(6)
        self.state = np.zeros((4, K.N_STATE))
        self.zi = np.zeros((4, MAX_SECTIONS, 2))

    def tare(self, volts: np.ndarray) -> np.ndarray:
        """Bias = mean no-load volts over the calibration window (ATI protocol)."""
        self.bias = np.asarray(volts, dtype=float).mean(axis=0)
        return self.bias

    def hold(self, positions: np.ndarray) -> None:
        """Hold at ``positions``; the next step assigns modes from a standstill."""
        self.state[:] = 0.0
        self.state[:, K.S_X] = positions
        self.state[:, K.S_HOLD] = positions
        self.state[:, K.S_MODE] = K.MODE_LOCKED
        self.zi[:] = 0.0

    def step(self, k: int, volts_sub: np.ndarray, theta_meas: float, plan: StepPlan,
             load_out: np.ndarray, hz_out: np.ndarray) -> int:
        """One step (the daq path; the sim runs the same kernel inside its loop)."""
        return K.controller_step(k, volts_sub, self.bias, self.calib, theta_meas, plan.traj,
                                 plan.mode, plan.weight, plan.passive, plan.extra, plan.sos,
                                 self.zi, plan.limits, plan.cmap, plan.dt, self.range_volts,
                                 self.state, load_out, hz_out)

    @property
    def commands(self) -> np.ndarray:
        return self.state[:, K.S_X].copy()
