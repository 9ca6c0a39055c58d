# log(0) = -inf at the first sample: the drives would be sent an infinite position
recipe: traj-log-zero
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm, pivot: 0.0}
flow: {U: 0.10 m/s}
trial: {duration: 2 s}
axes:
  theta:
    active: {trajectory: expression, expression: "0.01 * log(t)"}
