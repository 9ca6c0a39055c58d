# yaml-language-server: $schema=../schema/recipe.schema.json
# Vertical-axis turbine surrogate (paper section 4.2, eqs. 20-21, Fig. 10, Table 2):
# X and Y trace the blade orbit X = R sin(psi), Y = R cos(psi), psi = 2 pi f_orb t, and
# theta follows the orbital phase with an added pitch schedule,
# Theta = psi + theta0 sin(psi); Z is locked.  One trial: the representative case of
# Fig. 10 (f_orb = 0.40 Hz, lambda = 2.51, theta0 = 8 deg).
#
# theta turns one revolution per orbit, so the number of orbits is bounded by the rig's
# theta command range (continuous: +-16 rev, itself assumed in the rig file): 15 orbits
# (assumed) end inside the range.  The sensor cable does not
# wind (section 4.2), but the runtime must unwind theta after the trial.
recipe: vawt
description: VAWT blade surrogate, X-Y orbit with phase-locked blade pitch (paper section 4.2)
rig: rigs/isu-4axis.yaml
model: {profile: NACA0018, chord: 0.08 m, span: 0.32 m, pivot: 0.25}   # section 4.2; pivot assumed (quarter chord, not given)
flow: {U: 0.20 m/s}            # section 4.2
params:
  D: 0.40 m                    # turbine diameter (section 4.2)
  f_orb: 0.40 Hz               # orbital frequency (section 4.2)
  theta0: 8 deg                # pitch amplitude (section 4.2, Fig. 10(b))
  n_orbits: 15                 # assumed: 3 transient + 10 recorded + 2 spare orbits; <= 16 (theta range)
  n_ramp: 1                    # assumed: spin up from rest over 1 cycle of the clock, and down at the end
derive:
  R: D / 2                     # orbital radius 0.20 m (section 4.2)
  omega: 2 * pi * f_orb        # orbital angular speed
  lam: omega * R / U           # tip-speed ratio lambda = omega R / U = 2.51 (section 4.2)
  T_motion: n_orbits / f_orb   # 37.5 s of motion
trial:
  duration: T_motion
  settle: {before: 4 s, after: 4 s}   # assumed: as in section 3.2
  clock: f_orb
  skip_cycles: 3               # assumed: transient orbits
  cycles: 10                   # assumed: recorded orbits for phase averaging (Fig. 10(c))
axes:
  X:
    active: {trajectory: orbit, radius: R, frequency: f_orb, ramp_cycles: n_ramp}   # X = R sin(psi) (eq. 20)
    command_range: orbit       # +-0.3 m: 0.064 mm steps (the whole stroke's 0.16 mm load the sensor)
  Y:
    active: {trajectory: orbit, radius: R, frequency: f_orb, ramp_cycles: n_ramp}   # Y = R cos(psi) (eq. 20)
  Z: locked                    # section 4.2
  theta:
    # Theta = psi + theta0 sin(psi) (eq. 21), psi the orbital phase
    # ~13 turns: the rig file's +-16 rev range (the drive set to it: --drive-ranges
    # X=orbit,theta=continuous), whose counter steps are 0.10-0.56 deg over these positions
    command_range: continuous
    active:
      trajectory: expression
      # eq. 21, Theta = psi + theta0 sin(psi), with the paper's Theta positive in the orbit's
      # sense of turning.  In cps's frame (+Z down, theta about +Z) the orbit X = R sin(psi),
      # Y = R cos(psi) turns by -psi, so the blade keeps its leading edge into its motion with
      # theta = -(psi + theta0 sin(psi)); +psi would counter-rotate it (trailing edge first).
      expression: -(psi + theta0 * sin(psi))
      # the orbit's own phase: 2 pi f_orb t once spun up (ramp_phase is what orbit uses)
      where:
        psi: ramp_phase(t, f_orb, n_ramp, T_motion)
# The blade turns through 360 deg in the lab frame every orbit and meets the flow at
# large angles; the small-angle thin-airfoil model does not apply (sim only).
simulation: {hydro: flat_plate}
# "The force/torque sensor remained at a fixed orientation relative to its cable while the
# blade completed the virtual orbit" (section 4.2): the sensor sits above the theta axis,
# fixed in the lab, so every load here is in the lab frame (the kernel, the sim and
# cps analyze follow it).
sensor_mount: {orientation: fixed}
