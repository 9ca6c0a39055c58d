# '6.28 rad/s' for a frequency: pint reads it as 6.28 Hz (angles are dimensionless), 2 pi too fast
recipe: unit-frequency-in-rad-per-s
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm, pivot: 0.0}
flow: {U: 0.10 m/s}
trial: {duration: 2 s}
axes:
  theta:
    active: {trajectory: sine, amplitude: 5 deg, frequency: 6.28 rad/s, ramp_cycles: 1}
