#!/usr/bin/env python3
"""Diagnosis plots and grid results: analogues of the paper's Figs. 3-5 and the two grids.

Writes into --out (default out/diagnosis/):
  fig3_known_mu_phi.png        diag-known-mu: phi of the four wheels (paper Fig. 3)
  fig4_unknown_mu.png          diag-unknown-mu: mu_hat of the four wheels (paper Fig. 4)
  fig5_model_error.png         diag-model-error: mu_hat, k_hat and e_k with the eq. 36 bound
                               (paper Fig. 5)
  grid.md                      reproduction numbers (perfect and default sensors), the
                               no-false-alarm grid and the detection grid as markdown tables

Reproductions use perfect sensors (the paper's assumption, Sec. 2.1); the grids use the plant's
default sensor noise. Everything runs in-process on the plant core (fourwia_plant.sim.PlantSim).

Usage: python3 scripts/plot_diagnosis.py [--out out/diagnosis] [--no-grids]
"""

import argparse
import math
import os
import sys
import time

from _srcpath import add_source_paths

add_source_paths()

import matplotlib  # noqa: E402

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fourwia_eval.runner import (  # noqa: E402
    WHEELS,
    detection_grid,
    detection_markdown,
    no_false_alarm_grid,
    no_false_alarm_markdown,
    run_diagnosis,
)

COLOURS = ('tab:blue', 'tab:orange', 'tab:red', 'tab:green')


def _wheels(ax, t, values, label):
    for i, name in enumerate(WHEELS):
        ax.plot(t, values[:, i], color=COLOURS[i], label=f'{label} {name}')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=7, ncol=2)


def _shade_cannot_tell(ax, run):
    """Grey background where no wheel is excited ('cannot tell')."""
    idle = ~run.excited.any(axis=1)
    start = None
    for t, flag in zip(run.t_s, idle):
        if flag and start is None:
            start = t
        elif not flag and start is not None:
            ax.axvspan(start, t, color='0.9', zorder=0)
            start = None
    if start is not None:
        ax.axvspan(start, run.t_s[-1], color='0.9', zorder=0)


def plot_fig3(run, path: str) -> None:
    """phi of the four wheels, friction known (Fig. 3 analogue)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    _wheels(ax, run.t_s, run.phi_nm, 'phi')
    ax.axhline(-36.0, color='k', ls=':', lw=1, label='-36 Nm')
    ax.axvline(run.fault_onset_s, color='grey', ls='--', lw=1)
    ax.set_xlabel('time (s)')
    ax.set_ylabel('phi (N m)')
    ax.set_title('Known friction: mu 0.8, 40 km/h, 90 Nm, rl gain x0.6 at 3 s')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_fig4(run, path: str) -> None:
    """mu_hat of the four wheels, friction unknown (Fig. 4 analogue)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    _wheels(ax, run.t_s, run.mu_hat, 'mu_hat')
    ax.axhline(run.mu, color='k', ls=':', lw=1)
    ax.axvline(run.fault_onset_s, color='grey', ls='--', lw=1)
    if not math.isnan(run.detection_time_s):
        ax.axvline(run.detection_time_s, color='r', ls=':', lw=1)
    ax.set_xlabel('time (s)')
    ax.set_ylabel('mu_hat (-)')
    ax.set_title('Unknown friction: mu 0.4, 15 km/h, 90 Nm, rl gain x0.6 at 3 s')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_fig5(run, path: str) -> None:
    """mu_hat, k_hat and e_k with the eq. 36 bound, tire-force model error (Fig. 5 analogue)."""
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    _wheels(axes[0], run.t_s, run.mu_hat, 'mu_hat')
    axes[0].axhline(run.mu, color='k', ls=':', lw=1)
    axes[0].set_ylabel('mu_hat (-)')
    axes[0].set_title('Model error: mu 0.8, 50 km/h, k0 30, |d| <= 25 N, rl gain x0.6 at 3 s')
    _wheels(axes[1], run.t_s, run.k_hat, 'k_hat')
    axes[1].axhline(18.0, color='k', ls=':', lw=1)
    axes[1].set_ylabel('k_hat (N m per u)')
    _wheels(axes[2], run.t_s, run.e_k, 'e_k')
    thr = run.threshold[:, 0]
    axes[2].plot(run.t_s, thr, 'k--', lw=1, label='eq. 36 bound')
    axes[2].plot(run.t_s, -thr, 'k--', lw=1)
    _shade_cannot_tell(axes[2], run)
    axes[2].set_ylabel('e_k (-); grey: cannot tell')
    axes[2].set_xlabel('time (s)')
    for ax in axes:
        ax.axvline(run.fault_onset_s, color='grey', ls='--', lw=1)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def reproduction_rows(runs: dict) -> str:
    """Markdown table of the measured numbers of the three cases."""
    lines = ['| case | sensors | measured | target |', '|---|---|---|---|']
    healthy = [0, 1, 3]
    for sensors, (known, unknown, model) in runs.items():
        after = known.window(4.0, 99.0)
        phi_rl = known.phi_nm[after, 2]
        settled = known.window(1.0, 99.0)
        inside = known.t_s[(known.t_s >= 3.0) & (np.abs(known.phi_nm[:, 2] + 36.0) <= 3.6)]
        t_in = inside[0] - 3.0 if inside.size else math.nan
        lines.append(
            f'| diag-known-mu | {sensors} | phi_rl over 4-6 s in [{phi_rl.min():.2f}, '
            f'{phi_rl.max():.2f}] Nm (first within 10 % at +{t_in:.2f} s); healthy max |phi| '
            f'after 1 s {np.abs(known.phi_nm[settled][:, healthy]).max():.2f} Nm; isolated '
            f'{_name(known.isolated_wheel)} at {known.detection_time_s:.3f} s '
            f'| -36 Nm +-10 % within 1 s; others within 3 Nm |')
        before = unknown.window(2.5, 3.0)
        late = unknown.window(4.0, 99.0)
        lines.append(
            f'| diag-unknown-mu | {sensors} | healthy mu_hat 2.5-3 s in '
            f'[{unknown.mu_hat[before].min():.3f}, {unknown.mu_hat[before].max():.3f}]; after 4 s '
            f'rl {unknown.mu_hat[late, 2].mean():.2f} vs others '
            f'{unknown.mu_hat[late][:, healthy].mean():.2f}; isolated '
            f'{_name(unknown.isolated_wheel)} at {unknown.detection_time_s:.3f} s '
            f'| within 0.05 of 0.4; rl departs; rl isolated |')
        late = model.window(4.0, 99.0)
        exc = model.excited[:, healthy]
        ratio = np.abs(model.e_k[:, healthy]) / model.threshold[:, healthy]
        lines.append(
            f'| diag-model-error | {sensors} | k_hat_rl over 4-6 s mean '
            f'{model.k_hat[late, 2].mean():.2f} (range {model.k_hat[late, 2].min():.2f}-'
            f'{model.k_hat[late, 2].max():.2f}); healthy max |e_k|/bound '
            f'{ratio[exc].max():.2f}; isolated {_name(model.isolated_wheel)} at '
            f'{model.detection_time_s:.3f} s '
            f'| k_hat_rl within 10 % of 18; healthy inside eq. 36 |')
    return '\n'.join(lines)


def _name(index: int) -> str:
    return WHEELS[index] if index >= 0 else 'none'


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--out', default=os.path.join('out', 'diagnosis'),
                        help='output directory (default out/diagnosis)')
    parser.add_argument('--no-grids', action='store_true', help='skip the two grids')
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    runs = {}
    for sensors in ('perfect', 'default'):
        runs[sensors] = (run_diagnosis('diag-known-mu', sensors=sensors, phi0=5.0),
                         run_diagnosis('diag-unknown-mu', sensors=sensors),
                         run_diagnosis('diag-model-error', sensors=sensors))
    known, unknown, model = runs['perfect']
    plot_fig3(known, os.path.join(args.out, 'fig3_known_mu_phi.png'))
    plot_fig4(unknown, os.path.join(args.out, 'fig4_unknown_mu.png'))
    plot_fig5(model, os.path.join(args.out, 'fig5_model_error.png'))
    text = ['# Diagnosis results (measured)', '',
            '## Reproductions of Sec. 5.1 (perfect = paper assumption; default = plant noise)', '',
            reproduction_rows(runs), '']
    if not args.no_grids:
        healthy = no_false_alarm_grid()
        faulty = detection_grid()
        text += ['## No-false-alarm grid (healthy, constant torque, default sensor noise, 4 s)',
                 '', 'Torque levels: front-tire friction utilisation 0.1 / 0.4 / 0.8, capped at '
                 '95 % of the motor limit; excited share = fraction of wheel-samples where a '
                 'decision could be made.', '', no_false_alarm_markdown(healthy), '',
                 '## Detection grid (default sensor noise, fault at 2.5 s, 4.5 s runs)', '',
                 detection_markdown(faulty), '']
    text.append(f'Generated in {time.perf_counter() - t0:.1f} s.')
    with open(os.path.join(args.out, 'grid.md'), 'w', encoding='utf-8') as handle:
        handle.write('\n'.join(text) + '\n')
    print('\n'.join(text))
    print(f'wrote {args.out}/fig3_known_mu_phi.png, fig4_unknown_mu.png, fig5_model_error.png, '
          f'grid.md')
    return 0


if __name__ == '__main__':
    sys.exit(main())
