# Golden error: continuous theta held beyond its command frequency range
recipe: golden-err-command-frequency
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 2 s}
axes:
  theta: {command_range: continuous, active: {trajectory: hold, position: 17 rev}}
