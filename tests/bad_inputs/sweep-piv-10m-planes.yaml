# 10^7 PIV planes: each was made (one pint parse) before the trial count applied (hung)
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 3 s}
axes:
  Z: locked
  theta: {active: {trajectory: sine, amplitude: 5 deg, frequency: 1 Hz, ramp_cycles: 1}}
piv:
  scan: {axis: Z, positions: {from: 0 mm, to: 10 mm, step: 0.000001 mm}, hold: 0.5 s, image_pairs: 10}
