# an expression trajectory that is NaN for t < 1 s (sqrt of a negative): every '>' check passes a NaN
recipe: traj-nan-samples
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm, pivot: 0.0}
flow: {U: 0.10 m/s}
trial: {duration: 2 s}
axes:
  theta:
    active: {trajectory: expression, expression: "0.1 * sqrt(t - 1)"}
