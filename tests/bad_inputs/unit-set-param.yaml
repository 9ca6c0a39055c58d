# --set gives the parameter a mass where it is used as a time
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
params: {T: 2 s}
trial: {duration: T}
axes:
  Y: {active: {trajectory: cosine, amplitude: 1 cm, frequency: 1 Hz}}
