# rig file: control_rate 1 MHz (and an F/T rate of 1 MHz): above the 10 kHz the loop can keep
recipe: bad-input
rig: rigs/control-rate-1mhz.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 3 s, settle: {before: 0.5 s, after: 0.5 s}}
axes:
  theta: {active: {trajectory: sine, amplitude: 5 deg, frequency: 1 Hz, ramp_cycles: 1}}
