# a sweep of lengths used as theta's (an angle's) amplitude
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
sweep:
  grid:
    A: [1 cm, 2 cm]
trial: {duration: 2 s}
axes:
  theta: {active: {trajectory: cosine, amplitude: A, frequency: 1 Hz}}
