# a sine without a ramp in 6 trials: it starts and stops at full speed (said once, with the trials)
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
sweep: {grid: {f: [0.5 Hz, 1 Hz, 1.5 Hz]}, repeats: 2}
trial: {duration: 4 / f, settle: {before: 0.5 s, after: 0.5 s}}
axes:
  theta: {active: {trajectory: sine, amplitude: 5 deg, frequency: f}}
