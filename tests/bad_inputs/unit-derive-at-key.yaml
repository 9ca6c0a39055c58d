# a derived natural frequency whose dimension is not a frequency (sqrt(kappa / m) with kappa in N m)
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
params: {kappa: 0.3 N m, m: 4 kg}
derive:
  f_n: sqrt(kappa / m) / (2 * pi)
trial: {duration: 4 s}
axes:
  Y: {active: {trajectory: cosine, amplitude: 1 cm, frequency: f_n}}
