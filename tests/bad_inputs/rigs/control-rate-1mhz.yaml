# yaml-language-server: $schema=../../schema/rig.schema.json
# The ISU four-axis cyber-physical water-tunnel rig (paper section 2, Table 1).
# Values the paper gives are cited; values it does not give are marked "# assumed"
# and are conservative guesses to be replaced by measurements on the real rig.
# Positions are in the recipe frame: 0 is the centre of each axis (the home position).
rig: isu-4axis
description: Four-axis gantry over the ISU recirculating water tunnel (X, Y, Z, theta)
control_rate: 1 MHz
lag: 11 ms                     # measured command -> position lag, Fig. 5 / section 2.4

axes:
  X:                           # streamwise, +X against the flow; 2 x ServoBelt LoopTrack
    kind: linear
    travel: [-1.35 m, 1.35 m]  # 2.7 m stroke (Table 1)
    home: 0 m
    max_speed: 4 m/s           # Table 1
    max_acceleration: 10 m/s^2 # assumed
    transmission: {lead: 75 mm, gearbox: 1}   # 75 mm/rev (Table 1)
    physical_mass: 0.8 kg      # assumed: payload below the F/T sensor
    command: {position: [-1.35 m, 1.35 m], frequency: [1 kHz, 6 kHz]}   # section 2.4
    servo: {bandwidth: 40 Hz, damping_ratio: 0.7}  # assumed (simulator): group delay 5.6 ms
  Y:                           # transverse; ServoBelt LoopTrack
    kind: linear
    travel: [-0.375 m, 0.375 m]  # 0.75 m stroke (Table 1)
    home: 0 m
    max_speed: 4 m/s           # Table 1
    max_acceleration: 10 m/s^2 # assumed
    transmission: {lead: 75 mm, gearbox: 1}
    physical_mass: 0.8 kg      # assumed
    command: {position: [-0.375 m, 0.375 m], frequency: [1 kHz, 3 kHz]}  # section 2.4
    servo: {bandwidth: 40 Hz, damping_ratio: 0.7}  # assumed
  Z:                           # vertical, +Z down; ServoBelt Standard, brake
    kind: linear
    travel: [-0.25 m, 0.25 m]  # ~0.5 m stroke (Table 1)
    home: 0 m
    max_speed: 4 m/s           # Table 1
    max_acceleration: 5 m/s^2  # assumed (vertical, braked axis)
    transmission: {lead: 75 mm, gearbox: 1}
    physical_mass: 0.8 kg      # assumed
    command: {position: [-0.25 m, 0.25 m], frequency: [1 kHz, 2 kHz]}    # section 2.4
    brake: true                # Teknic NEMA 34 brake (section 2.1)
    servo: {bandwidth: 30 Hz, damping_ratio: 0.8}  # assumed
  theta:                       # rotation about +Z; ClearPath MCPV 2341S + Neugart 10:1
    kind: rotary
    travel: null               # continuous (gearbox output, Table 1)
    home: 0 deg
    max_speed: 360 deg/s       # assumed
    max_acceleration: 10000 deg/s^2   # assumed
    transmission: {gearbox: 10}        # 10:1 (Table 1)
    encoder: {counts_per_rev: 20000}   # US Digital E3 (Table 1)
    physical_mass: 0.0002 kg m^2       # assumed: foil and shaft below the sensor
    command: {position: [-16 rev, 16 rev], frequency: [5 kHz, 10 kHz]}  # section 2.4; range assumed
    servo: {bandwidth: 40 Hz, damping_ratio: 0.7}  # assumed

ft_sensor:                     # ATI Mini40 IP65, 4000 Hz, +-10 V (section 2.1)
  model: ATI Mini40 IP65
  rate: 1 MHz
  range: 10 V
  resolution_bits: 16          # PCIe-6363 analog inputs
  # Nominal matrix (N or N m per volt), assumed: the real one comes from the
  # sensor's ATI .cal file (set calibration_file instead).
  calibration:
    - [ 4.00,  0.04, -0.02,  0.00,  0.00,  0.01]
    - [-0.03,  4.00,  0.02,  0.00,  0.00, -0.01]
    - [ 0.05, -0.04, 12.00,  0.00,  0.00,  0.00]
    - [ 0.00,  0.00,  0.00,  0.20,  0.002, 0.00]
    - [ 0.00,  0.00,  0.00, -0.002, 0.20,  0.00]
    - [ 0.00,  0.00,  0.00,  0.00,  0.00,  0.20]
  noise: 2 mV                  # assumed RMS (simulator)
  bias: [0.12, -0.08, 0.30, 0.02, -0.05, 0.04]   # assumed no-load offsets (simulator)

tunnel:
  max_speed: 1 m/s             # section 2.1
  test_section: [3 m, 1 m, 0.5 m]

wiring:                        # NI PCIe-6363 (4 counters + 1 frequency generator)
  device: Dev1
  product: PCIe-6363
  ft: [ai0, ai1, ai2, ai3, ai4, ai5]
  ft_terminal: differential
  commands: {X: ctr0, Y: ctr1, Z: freqout, theta: ctr2}
  encoders: {theta: ctr3}
  brake: port0/line0
  trigger_port: /dev/ttyACM0   # Teensy PIV trigger (section 4.4)

limits:
  max_trials: 100000
  max_trial_duration: 4 h
  passive_max_omega_dt: 0.2
