# virtual_inertia on a linear axis
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 3 s, settle: {before: 0.5 s, after: 0.5 s}}
axes:
  Y: {passive: {virtual_inertia: 0.002, stiffness: 10}}
