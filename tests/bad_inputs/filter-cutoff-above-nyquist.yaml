# filter cutoff above Nyquist, through an expression
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 3 s, settle: {before: 0.5 s, after: 0.5 s}}
axes:
  theta: {passive: {inertia: 0.01 kg m^2, stiffness: 0.1 N m/rad, load: Mz, filter: {cutoff: 2 * 450}}}
