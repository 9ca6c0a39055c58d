# Golden error: a blend longer than its active segment
recipe: golden-err-blend
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 2 s}
axes:
  theta:
    start: active
    active: {trajectory: sine, amplitude: 10 deg, frequency: 1 Hz, phase: 90 deg}
    passive: {inertia: 0.002 kg m^2}   # clears the loop gain margin (docs/stability.md)
    switches:
      - {to: passive, at: 90 deg}
      - {to: active, at: 135 deg, blend: 0.9 s}
