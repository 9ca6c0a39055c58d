# a passive axis's load channel in lower case: 'mz' for 'Mz'
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm, pivot: 0.25}
flow: {U: 0.1 m/s}
trial: {duration: 3 s}
axes:
  theta: {passive: {inertia: 0.002 kg m^2, stiffness: 0.05 N m/rad, load: mz}}
