# Healthy driving for the threshold fit (scripts/campaign.py fit): 300 drives over the
# manoeuvres, frictions, speeds and noise seeds, no fault (about 0.8 h of driving).
name: thresholds
description: 300 healthy drives for fitting d0 and the debounce
seed: 77
blocks:
  - name: healthy
    sample: random
    runs: 300
    axes:
      scenario: [j-turn, lane-change, straight-line, diag-known-mu, diag-unknown-mu]
      controller: ftc
      mu: {uniform: [0.3, 1.0]}
      speed_scale: {uniform: [0.7, 1.3]}
      seed: {randint: [0, 99999]}
      tire_mismatch: [none, none, 'B=0.9,D=0.95', 'B=1.1', 'front.D=0.9,rear.D=1.1']
