# Golden error: a lock where the pitch is moving stops it within one control step, and
# the way back from the hold to the trajectory is a position step (issue 13)
recipe: golden-err-switch-step
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 0.10 m, span: 0.38 m, pivot: 0.25}
flow: {U: 0.1 m/s}
trial: {duration: 4 s}
axes:
  theta:
    start: active
    active: {trajectory: sine, amplitude: 10 deg, frequency: 1 Hz, phase: 90 deg}  # at rest at 0, 0.5, 1 s ...
    locked: {}
    switches:
      - {to: locked, time: 0.25 s}    # moving at 2 pi 10 deg/s
      - {to: active, time: 1.5 s}     # back to -10 deg from the 0.063 deg held
