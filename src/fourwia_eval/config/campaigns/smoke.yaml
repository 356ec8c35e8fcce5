# Smoke campaign (about 50 runs, under a minute on 2 cores): every wheel, a spread of severities,
# onsets and frictions on the three manoeuvres with the three controllers, plus healthy driving.
# Runs in the test suite end to end (src/fourwia_eval/test/test_campaign_smoke.py).
name: smoke
description: every wheel, severity, friction and controller once or twice; healthy driving
seed: 14
duration_s: 6.0               # s, every run (faults start between 1.5 and 3.5 s)
blocks:
  - name: faults
    sample: random
    runs: 12                  # draws; x 3 controllers = 36 runs
    cross: [controller]
    axes:
      scenario: [j-turn, lane-change, straight-line]
      controller: [ftc, no-reconfig, open-loop]
      fault_wheel: [fl, fr, rl, rr]
      severity: {uniform: [0.1, 1.0]}     # lost fraction of the motor gain (factor 1 - severity)
      onset_s: {uniform: [1.5, 3.5]}      # s
      mu: {uniform: [0.4, 1.0]}
      speed_scale: [0.8, 1.0, 1.2]
      tire_mismatch: [none, 'B=0.9,D=0.95']   # plant tire factors (--plant-tire)
      seed: {randint: [0, 9999]}          # sensor-noise seed
  - name: healthy
    sample: grid
    axes:
      scenario: [j-turn, lane-change, straight-line, diag-known-mu, diag-unknown-mu,
                 diag-model-error]
      mu: [0.5, 0.9]          # 6 x 2 = 12 healthy runs
      seed: [1]
