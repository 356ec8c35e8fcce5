# Standard campaign (600 runs): the detection statistics of the report. Random draws over every
# axis, each draw run with the three controllers (they share the fault-free reference path, so a
# task runs them together), plus 120 healthy drives for the false-alarm rate.
name: standard
description: 160 fault draws x 3 controllers + 120 healthy drives, full scenario durations
seed: 2026
blocks:
  - name: faults
    sample: random
    runs: 160
    cross: [controller]
    axes:
      scenario: [j-turn, lane-change, straight-line]
      controller: [ftc, no-reconfig, open-loop]
      fault_wheel: [fl, fr, rl, rr]
      severity: {uniform: [0.05, 1.0]}    # lost fraction of the motor gain
      onset_s: {uniform: [1.5, 4.0]}      # s
      mu: {uniform: [0.3, 1.0]}
      speed_scale: [0.8, 1.0, 1.2]
      tire_mismatch: [none, none, 'B=0.9,D=0.95', 'B=1.1', 'front.D=0.9,rear.D=1.1']  # plant tire
      seed: {randint: [0, 99999]}
  - name: healthy
    sample: random
    runs: 120
    axes:
      scenario: [j-turn, lane-change, straight-line, diag-known-mu, diag-unknown-mu]
      controller: ftc
      mu: {uniform: [0.3, 1.0]}
      speed_scale: [0.8, 1.0, 1.2]
      seed: {randint: [0, 99999]}
      tire_mismatch: [none, none, 'B=0.9,D=0.95', 'B=1.1', 'front.D=0.9,rear.D=1.1']
