# a blend given as a list: a time or {time, shape}
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 0.10 m, span: 0.38 m}
flow: {U: 0.1 m/s}
trial: {duration: 4 s}
axes:
  theta:
    start: active
    active: {trajectory: sine, amplitude: 10 deg, frequency: 1 Hz, phase: 90 deg}
    passive: {inertia: 0.02 kg m^2, load: Mz}
    switches:
      - {to: passive, at: 90 deg}
      - {to: active, at: 135 deg, blend: [0.1 s, quintic]}
