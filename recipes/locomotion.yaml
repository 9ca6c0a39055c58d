# yaml-language-server: $schema=../schema/recipe.schema.json
# Active-heave / passive-surge locomotion (paper section 4.3, Fig. 11, Table 2): a rigid
# rectangular plate (a simplified fish tail) heaves sinusoidally on Y while the measured
# streamwise force drives X through a mass-only virtual model m x'' = F_x; Z and theta
# are locked.  One trial over the 4 s interval the paper shows (Fig. 11(b)-(c)).
#
# Plate 100 mm x 76.5 mm ("length" x "width", section 4.3): the paper does not say which
# is which; assumed: the 100 mm length is the chord (streamwise, along the flow, as the
# length of a tail) and the 76.5 mm width is the span (vertical, along Z).
#
# The paper writes the surge model as m_virtual x'' = F_x with m_virtual = 3 kg (section
# 4.3), and section 2.2 defines the effective mass m = m_physical + m_virtual (eq. 1): the
# recipe gives virtual_mass as the paper writes it, and the effective surge mass is
# 3 kg + the rig's payload (3.8 kg with the rig file's assumed 0.8 kg).
recipe: locomotion
description: Heaving plate with force-driven passive surge, fish-tail surrogate (paper section 4.3)
rig: rigs/isu-4axis.yaml
model: {profile: plate, chord: 100 mm, span: 76.5 mm, pivot: 0.0}   # pivot assumed: mounted at its leading edge
flow: {U: 0.20 m/s}            # section 4.3
params:
  A: 0.04 m                    # heave amplitude: 0.08 m peak to peak, +-0.04 m (section 4.3)
  f: 2 Hz                      # forcing frequency (section 4.3)
  m_surge: 3 kg                # m_virtual (section 4.3)
derive:
  St: f * (2 * A) / U          # Strouhal number on the peak-to-peak amplitude: 0.80 (section 4.3)
trial:
  duration: 4 s                # the 4 s interval of Fig. 11 (section 4.3): 8 heave cycles
  # assumed: 2 s at rest before; no settle after: the free (undamped, spring-less) surge
  # would keep coasting upstream once the heave stops, so the trial ends with the motion.
  settle: {before: 2 s, after: 0 s}
axes:
  Y:
    # Sinusoidal heave, +-0.04 m about equilibrium (section 4.3), written as a cosine
    # (assumed phase, as the section 3.2 heave h0 cos(2 pi f t)): it starts at rest at +A,
    # so the heave does not begin with a 0.5 m/s velocity step (with sine the simulated
    # inertial load of that step saturates the F/T sensor's Fy channel).
    active: {trajectory: cosine, amplitude: A, frequency: f}
  X:
    # m x'' = F_x: body drag, structural damping and added-mass variation set to zero
    # (section 4.3), so no damping and no stiffness: the plate is free to surge.
    # The thrust drives the plate upstream (+X) without any restoring force, so it starts
    # near the downstream end of the 2.7 m X stroke (assumed: X = -1.2 m, leaving ~2.5 m
    # for the surge; at X = 0 the simulated surge leaves the travel within the 4 s).  A
    # passive axis always starts at the rig home, so X is held locked there through the
    # settle and released to passive at the start of the motion (time switch at 0 s).
    start: locked
    locked: {at: -1.2 m}
    passive: {virtual_mass: m_surge, damping: 0, stiffness: 0, load: Fx, frame: lab, on_limit: abort-trial}
    switches: [{to: passive, time: 0 s}]
  Z: locked                    # section 4.3
  theta: locked                # section 4.3
# Thrust of a heaving plate at theta = 0 is leading-edge suction, which the thin-airfoil
# model has and the flat-plate model does not (it would only give drag); sim only.
simulation: {hydro: theodorsen}
