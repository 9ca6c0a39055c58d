# a mode switch to a misspelt mode
recipe: bad-input
rig: ../../recipes/rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 15.2 cm}
flow: {U: 0.1 m/s}
trial: {duration: 4 s}
axes:
  Y:
    active: {trajectory: cosine, amplitude: 1 cm, frequency: 1 Hz}
    passive: {mass: 5 kg}
    switches: [{time: 2 s, to: pasive}]
