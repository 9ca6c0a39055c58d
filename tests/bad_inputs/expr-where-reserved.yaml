# a where name that is a keyword: 'if' cannot be read back in the expression
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 3 s, settle: {before: 0.5 s, after: 0.5 s}}
axes:
  theta: {active: {trajectory: expression, expression: '0.01 * sin(2*pi*t)', where: {if: t * 2}}}
