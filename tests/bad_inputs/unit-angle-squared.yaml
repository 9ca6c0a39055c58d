# '5 deg deg' is deg^2, which pint takes as dimensionless like an angle: a 0.087 deg amplitude
recipe: unit-angle-squared
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm, pivot: 0.0}
flow: {U: 0.10 m/s}
trial: {duration: 2 s}
axes:
  theta:
    active: {trajectory: sine, amplitude: 5 deg deg, frequency: 1 Hz, ramp_cycles: 1}
