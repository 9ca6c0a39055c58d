# Golden error: passive stiffness too high for the control rate (56 Hz: the loop with the
# rig's lag is unstable too)
recipe: golden-err-passive-stability
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 2 s}
axes:
  theta: {passive: {inertia: 0.001 kg m^2, stiffness: 100 N m/rad}}
