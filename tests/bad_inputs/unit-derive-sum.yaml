# a derived value that adds a speed and a length
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
derive:
  A: U + chord
trial: {duration: 2 s}
axes:
  Y: {active: {trajectory: cosine, amplitude: A, frequency: 1 Hz}}
