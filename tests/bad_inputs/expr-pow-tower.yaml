# 9**9**9 is 9**(9**9) as in Python: overflows (jinja read it as (9**9)**9 = 2e77 s)
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: '9**9**9', settle: {before: 0.5 s, after: 0.5 s}}
axes:
  theta: {active: {trajectory: sine, amplitude: 5 deg, frequency: 1 Hz, ramp_cycles: 1}}
