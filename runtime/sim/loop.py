"""The simulator's compiled loop: plant -> flow -> sensor -> controller, per step.

It calls the same :func:`controller_step` the daq backend calls once per
hardware-paced step; here the whole segment runs inside numba.  The flow
model is chosen by id (:data:`HYDRO_IDS`) so the loop can be cached on disk;
adding a model means adding it to :data:`MODELS` (``hydro.MODELS`` holds the models of
hydro.py; ``dynamic_stall`` is its own module) and one branch in :func:`hydro_step`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import kernel as K
from . import dynamic_stall as DS
from . import hydro as H
from .plant import (X_ACC, X_POS, X_VEL, drive_command, drive_input, encoder_reading, noise_rows,
                    sensor_load, sensor_volts, servo_step)

MODELS: dict[str, H.HydroModel] = {**H.MODELS, "dynamic_stall": H.HydroModel(
    "dynamic_stall", DS.DS_N_STATES, DS.dynamic_stall_init, DS.dynamic_stall_step,
    "Hansen-Gaunaa-Madsen indicial dynamic stall (Risø-R-1354) on the profile's published "
    "360-deg polar (Sheldahl & Klimas 1981), Theodorsen's added mass, finite span; "
    "profiles with a polar only (docs/flow-model.md)")}
HYDRO_IDS = {"theodorsen": 0, "flat_plate": 1, "none": 2, "dynamic_stall": 3}
HYDRO_STATES = max(MODELS[name].n_states for name in HYDRO_IDS)
THETA = 3


@njit(cache=True, inline="always")
def hydro_init(model, hs, hp, kin):
    if model == 0:
        H.theodorsen_init(hs, hp, kin)
    elif model == 1:
        H.flat_plate_init(hs, hp, kin)
    elif model == 3:
        DS.dynamic_stall_init(hs, hp, kin)
    else:
        H.none_init(hs, hp, kin)


@njit(cache=True, inline="always")
def hydro_step(model, hs, hp, kin, dt, out6):
    if model == 0:
        H.theodorsen_step(hs, hp, kin, dt, out6)
    elif model == 1:
        H.flat_plate_step(hs, hp, kin, dt, out6)
    elif model == 3:
        DS.dynamic_stall_step(hs, hp, kin, dt, out6)
    else:
        H.none_step(hs, hp, kin, dt, out6)


@njit(cache=True, inline="always")
def kinematics(ps, kin):
    """The foil moves as the measured rig: X, Y, theta and their derivatives."""
    kin[0], kin[1], kin[2] = ps[0, X_POS], ps[1, X_POS], ps[THETA, X_POS]
    kin[3], kin[4], kin[5] = ps[0, X_VEL], ps[1, X_VEL], ps[THETA, X_VEL]
    kin[6], kin[7], kin[8] = ps[0, X_ACC], ps[1, X_ACC], ps[THETA, X_ACC]


def scratch_arrays(n_sub: int) -> tuple[np.ndarray, ...]:
    """The work arrays of :func:`run_steps` (its last nine arguments), made once per backend."""
    return (np.empty((n_sub, 6)), np.empty((2, 6)), np.empty(6), np.empty(6), np.empty(9),
            np.empty(6), np.empty(4), np.empty(4), np.empty(4))


# The per-step functions it calls are inlined (``inline="always"``) and the loop
# is compiled without numba's reference counting (``_nrt=False``: it allocates
# nothing, every array is the caller's, scratch included): the atomic
# incref/decref of each array argument on each inlined call were ~40 % of a step
# (672 -> 427 ns per step on passive-pitch-validation, identical output).
@njit(cache=True, _nrt=False)
def run_steps(k0, k1, traj, mode, weight, passive, extra, sos, zi, limits, cmap, dt,
              bias_est, calib, cstate,
              ps, delay_buf, smooth, alpha, phi, gamma, omega, zeta, counts, payload, calib_inv,
              bias_true,
              noise_table, noise_state, range_volts, lsb, n_sub, hydro_model, hs, hp, load_prev,
              rec_load, rec_cmd, rec_meas, rec_vel, rec_acc, rec_mode, rec_hz, rec_volts,
              record, record_volts, status_out,
              volts, scratch, fluid, sensed, kin, load, hz, u, meas):
    """Run steps [k0, k1); returns the index of the last step run (k1 - 1 unless a
    fault stopped it, in which case ``status_out[0]`` holds the status).
    Each step's sensor noise is a random block of ``noise_table`` (see plant.noise_rows);
    ``load_prev`` is the previous step's load in the sensor frame (the samples of a step
    interpolate from it); ``smooth``/``alpha`` the drives' input smoothing
    (plant.drive_transport); the last nine arguments are :func:`scratch_arrays`."""
    D = delay_buf.shape[1]
    for k in range(k0, k1):
        # 1. servos follow the command issued D steps ago
        slot = k % D
        for i in range(4):
            u[i] = delay_buf[i, slot]
        servo_step(ps, u, phi, gamma, omega, zeta, dt)
        for i in range(4):  # every axis is measured in the sim (the kernel checks them)
            meas[i] = encoder_reading(ps[i, X_POS], counts[i])
            cstate[i, K.S_MEAS] = meas[i]
            cstate[i, K.S_MSET] = 1.0
        # 2. the flow on the moving foil, 3. what the sensor reads
        kinematics(ps, kin)
        hydro_step(hydro_model, hs, hp, kin, dt, fluid)
        sensor_load(fluid, ps, payload, sensed)
        sensor_volts(load_prev, sensed, calib_inv, bias_true,
                     noise_rows(noise_table, noise_state, n_sub), range_volts, lsb, volts, scratch)
        for c in range(6):
            load_prev[c] = sensed[c]
        # 4. the controller, exactly as on the rig
        status = K.controller_step(k, volts, bias_est, calib, meas[THETA], traj, mode, weight,
                                   passive, extra, sos, zi, limits, cmap, dt, range_volts,
                                   cstate, load, hz)
        for i in range(4):  # what each drive gets: the counter's level (issue 13), smoothed
            hz[i], u[i] = drive_command(hz[i], cmap, i)
            delay_buf[i, slot] = drive_input(smooth, alpha, i, u[i])
        if record:
            j = k
            for c in range(6):
                rec_load[j, c] = load[c]
            for i in range(4):
                rec_cmd[j, i] = u[i]
                rec_meas[j, i] = meas[i]
                rec_vel[j, i] = cstate[i, K.S_V]
                rec_acc[j, i] = cstate[i, K.S_A]
                rec_mode[j, i] = mode[k, i]
                rec_hz[j, i] = hz[i]
            if record_volts:
                for s in range(n_sub):
                    for c in range(6):
                        rec_volts[j * n_sub + s, c] = volts[s, c]
        if status != K.OK:
            status_out[0] = status
            return k
    status_out[0] = K.OK
    return k1 - 1
