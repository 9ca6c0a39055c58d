# Golden: X-Y orbit (section 4.2) with theta following psi + theta0 sin(psi) as an
# expression trajectory (functions inside the expression and its where names), both
# spun up from rest and down to rest with ramp_cycles / ramp_phase.
recipe: golden-orbit-expression
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0018, chord: 0.08 m, span: 0.32 m, pivot: 0.25}
flow: {U: 0.20 m/s}
params: {D: 0.40 m, f_orb: 0.5 Hz, theta0: 8 deg, n_ramp: 0.5}
derive:
  R: D / 2
  T_motion: 4 / f_orb
trial:
  duration: T_motion
  clock: f_orb
  cycles: 1
axes:
  X: {active: {trajectory: orbit, radius: R, frequency: f_orb, ramp_cycles: n_ramp}}
  Y: {active: {trajectory: orbit, radius: R, frequency: f_orb, ramp_cycles: n_ramp}}
  Z: locked
  theta:
    command_range: continuous   # two turns: beyond the default (pitch) range
    active:
      trajectory: expression
      expression: psi + theta0 * sin(psi)
      where:
        psi: ramp_phase(t, f_orb, n_ramp, T_motion)   # the orbit's own phase
