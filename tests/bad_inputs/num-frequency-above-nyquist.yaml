# 1e8 Hz at a 1 kHz control rate: the envelope checks tried a 4.5 GiB allocation
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 3 s}
axes:
  theta: {active: {trajectory: sine, amplitude: 5 deg, frequency: 1e8 Hz, ramp_cycles: 1}}
