# yaml-language-server: $schema=../schema/recipe.schema.json
# Passive-mode validation: active heave / passive pitch (paper section 3.2, eqs. 13-17,
# Fig. 7), after Williamson et al. (2019): f/f_n 0.30..2.90 step 0.20 x 3 repeats = 42
# trials of 4 s + 100 heave cycles + 4 s (about 5,300 s of rig time).
#
# Numbers from the paper are cited; numbers it does not give are marked "# assumed".
# The paper gives neither the centre-of-mass offset r (S = m_foil r) nor the inertia I
# ("defined using the user-defined virtual mass"), so both are built from m_foil:
#   r  = 0.04 c (assumed): a small offset of the virtual centre of mass aft of the pivot.
#        Chosen so the inertial forcing S h0 / I = 0.18 rad stays well below ~0.3 rad and the
#        pitch response peaks near f/f_n = 1 and falls off at high ratios (a solid
#        NACA 0012 would have r = 0.17 c, giving S h0 / I = 0.51 rad and a response that
#        hardly falls off).
#   rg = 0.235 c (assumed): radius of gyration about the centre of mass of a solid
#        NACA 0012 section (computed from the NACA thickness distribution).
#   I  = m_foil (r^2 + rg^2) = 1.55e-3 kg m^2 (parallel-axis theorem about the pivot).
recipe: passive-pitch-validation
description: Active heave / passive pitch NACA 0012, frequency-ratio sweep (paper section 3.2)
rig: rigs/isu-4axis.yaml
model: {profile: NACA0012, chord: 7.62 cm, span: 22.9 cm, pivot: 0.25}  # 3D-printed ABS; p/c = 0.25
flow:
  U: 0.128 m/s                 # section 3.2
  # Re = rho U c / mu ~ 7.46e3 (section 3.2) needs nu = mu / rho = U c / Re = 1.307e-6 m^2/s
  # (water at about 10 C); the default nu = 1.0e-6 would give Re = 9.75e3.
  nu: 1.307e-6 m^2/s
params:
  f_red: 0.50                  # reduced frequency f c / U held at 0.50 (section 3.2)
  h0: 1.91 cm                  # heave amplitude, h0/c = 0.25 (section 3.2)
  m_foil: 4.70 kg              # virtual foil mass (section 3.2)
  r_over_c: 0.04               # assumed: see header (centre-of-mass offset / chord)
  rg_over_c: 0.235             # assumed: see header (radius of gyration / chord, solid NACA 0012)
sweep:
  grid:
    f_ratio: {from: 0.30, to: 2.90, step: 0.20}   # f/f_n, 14 values (section 3.2)
  repeats: 3                                      # section 3.2
derive:
  f: f_red * U / chord                  # f_red = f c / U -> f = 0.840 Hz (same for every trial)
  f_n: f / f_ratio                      # virtual natural frequency f_n = sqrt(kappa/I) / 2 pi
  h0_over_c: h0 / chord                 # 0.25 (section 3.2)
  Re: U * chord / nu                    # rho U c / mu = 7.46e3 (section 3.2)
  r: r_over_c * chord                   # centre-of-mass offset from the pivot (assumed ratio)
  rg: rg_over_c * chord                 # radius of gyration (assumed ratio)
  S: m_foil * r                         # static moment S = m_foil r (section 3.2)
  I: m_foil * (r**2 + rg**2)            # pitch inertia about the pivot from the virtual mass
  kappa: I * (2 * pi * f_n)**2          # f_n = sqrt(kappa / I) / 2 pi (section 3.2)
  forcing_angle: S * h0 / I             # S h0 / I = 0.18 rad (kept well below ~0.3 rad)
trial:
  duration: 100 / f            # 100 heave cycles (section 3.2)
  settle: {before: 4 s, after: 4 s}   # 4 s stationary before, 4 s settling after (section 3.2)
  clock: f
  skip_cycles: 5               # transient cycles excluded (section 3.2)
  cycles: 90                   # recorded heave cycles (section 3.2)
axes:
  X: locked                    # remaining axes locked (section 3.2)
  Z: locked
  Y:
    # h(t) = h0 cos(2 pi f t) (eq. 13)
    active: {trajectory: cosine, amplitude: h0, frequency: f}
  theta:
    # I theta'' = M_p - kappa theta + S h'' cos(theta) (section 3.2); the paper's equation
    # has no damping term and the rig has no appreciable mechanical damping (section 2.2).
    # I and S are the whole foil's (effective): the kernel takes the payload's own inertia
    # and static moment off (the rig file's 0.8 kg, 7 mm aft: S 1.43e-2 -> 8.73e-3 kg m in
    # the kernel; cps compile prints both; docs/stability.md section 1).
    # No force filter: section 2.4 applies the 10 Hz Butterworth only "when required" and
    # section 3.2 does not say it was.
    passive:
      inertia: I
      stiffness: kappa
      damping: 0
      load: Mz
      extra: [{gain: S, signal: Y.acceleration, factor: cos(theta)}]
      limits: [-90 deg, 90 deg]   # assumed: safety bound, well above the expected response
      on_limit: abort-trial
