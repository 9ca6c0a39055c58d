# position is a key of the hold trajectory, not of an expression: the error must name it, not the expression
recipe: key-test
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm, pivot: 0.0}
flow: {U: 0.10 m/s}
trial: {duration: 2 s}
axes:
  theta:
    active: {trajectory: expression, expression: "0.1 * t", position: 3 deg}
