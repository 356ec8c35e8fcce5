#!/usr/bin/env python3
"""Plant plots: the paper's Fig. 2 analogue and an uncontrolled faulty straight-line run.

Writes (default directory out/plant/):
  fig2_tire_fx_vs_slip.png         normalised longitudinal force Fx/Fz vs slip ratio for several mu
  straight_line_uncontrolled.png   straight-line scenario, rr gain -> 0 at 2 s, equal-torque speed
                                   following: path (x, y) and yaw rate, healthy / no driver
                                   correction / driver lag 1 s / 2 s (eq. 47)

Usage: python3 scripts/plot_plant.py [--out-dir out/plant]
"""

import argparse
import os
import sys

from _srcpath import add_source_paths

add_source_paths()

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fourwia_model.kinematics import static_normal_loads  # noqa: E402
from fourwia_model.params import load_vehicle_params  # noqa: E402
from fourwia_model.tire import load_tire_model  # noqa: E402
from fourwia_plant.motors import FaultSchedule  # noqa: E402
from fourwia_plant.scenarios import load_scenario  # noqa: E402
from fourwia_plant.sensors import SensorModel  # noqa: E402
from fourwia_plant.sim import run_open_loop  # noqa: E402


def plot_fig2(path: str) -> None:
    """Fx/Fz versus slip ratio at zero slip angle for several friction coefficients."""
    tire = load_tire_model()
    fz = float(static_normal_loads(load_vehicle_params())[0])
    slip = np.linspace(0.0, 1.0, 1001)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for mu in (0.2, 0.4, 0.6, 0.8, 1.0):
        ax.plot(slip, tire.fx_pure(slip, fz, mu) / fz, label=f'mu = {mu:.1f}')
    ax.set_xlabel('slip ratio s (-)')
    ax.set_ylabel('normalised longitudinal force Fx / Fz (-)')
    ax.set_title('Tire Fx/Fz vs slip at different friction (paper Fig. 2 analogue)')
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.05)
    ax.grid(True, alpha=0.3)
    ax.legend(loc='lower right')
    inset = ax.inset_axes([0.55, 0.42, 0.4, 0.3])
    small = np.linspace(0.0, 0.02, 201)
    for mu in (0.2, 0.4, 0.6, 0.8, 1.0):
        inset.plot(small, tire.fx_pure(small, fz, mu) / fz)
    inset.set_title('small slip: curves merge', fontsize=8)
    inset.tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_straight_line(path: str) -> dict:
    """Uncontrolled straight-line run with the rr fault; returns the peak lateral errors."""
    sc = load_scenario('straight-line')
    perfect = SensorModel.perfect()
    runs = [('healthy', run_open_loop(sc, faults=FaultSchedule(), sensors=perfect)),
            ('rr -> 0 at 2 s, no correction', run_open_loop(sc, driver_lag_s=1e9,
                                                              sensors=perfect)),
            ('rr -> 0, driver lag 1 s', run_open_loop(sc, driver_lag_s=1.0, sensors=perfect)),
            ('rr -> 0, driver lag 2 s', run_open_loop(sc, driver_lag_s=2.0, sensors=perfect))]
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7.0, 7.0))
    peaks = {}
    for label, log in runs:
        ax1.plot(log['x_m'], log['y_m'], label=label)
        ax2.plot(log['t_s'], log['yaw_rate_radps'], label=label)
        peaks[label] = float(np.max(np.abs(log['y_m'])))
    ax1.set_xlabel('x (m)')
    ax1.set_ylabel('y (m)')
    ax1.set_ylim(-4.0, 1.0)
    ax1.set_title('Straight line 90 -> 103 km/h, mu 0.8, equal torques, no FTC')
    ax1.grid(True, alpha=0.3)
    ax1.legend(loc='lower left', fontsize=8)
    ax2.set_xlabel('t (s)')
    ax2.set_ylabel('yaw rate (rad/s)')
    ax2.axvline(2.0, color='k', lw=0.8, ls='--')
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return peaks


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out-dir', default=os.path.join('out', 'plant'))
    args = parser.parse_args()
    os.makedirs(args.out_dir, exist_ok=True)
    fig2 = os.path.join(args.out_dir, 'fig2_tire_fx_vs_slip.png')
    plot_fig2(fig2)
    print(f'wrote {fig2}')
    straight = os.path.join(args.out_dir, 'straight_line_uncontrolled.png')
    peaks = plot_straight_line(straight)
    print(f'wrote {straight}')
    for label, peak in peaks.items():
        print(f'  peak |y| {peak:6.2f} m  ({label}; 10 s run)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
