# a passive pitch too light against the payload and the added inertia at the rig's lag
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 22.9 cm, pivot: 0.25}
flow: {U: 0.128 m/s}
trial: {duration: 3 s, settle: {before: 0.5 s, after: 0.5 s}}
axes:
  theta: {passive: {virtual_inertia: 0.0003 kg m^2, stiffness: 0.05, load: Mz}}
simulation: {hydro: theodorsen}
