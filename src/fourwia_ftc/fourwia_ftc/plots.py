"""PNG analogues of the paper's Figs. 6-17 from closed-loop logs (matplotlib, Agg backend)."""

from __future__ import annotations

import os

import numpy as np

from fourwia_plant import WHEELS

_STYLE = {'ftc': ('tab:blue', '-'), 'no-reconfig': ('tab:orange', '--'),
          'open-loop': ('tab:red', ':'), 'constant-torque': ('tab:gray', '-')}


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _fault_lines(ax, onsets):
    for t in onsets:
        ax.axvline(t, color='k', lw=0.8, alpha=0.4)


def plot_runs(runs: dict, out_dir: str, scenario: str, onsets: list[float],
              reference: dict | None = None, lag_runs: dict | None = None) -> list[str]:
    """Write the figure set for one scenario; return the file paths.

    :param runs: controller -> log (closed_loop.run_scenario)
    :param out_dir: directory (created)
    :param scenario: scenario name (file prefix)
    :param onsets: fault onset times, s
    :param reference: log of the fault-free reference run (path plot), or None
    :param lag_runs: label -> log of extra runs (straight-line driver-lag study, Fig. 17)
    """
    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    files = []

    def save(fig, name):
        path = os.path.join(out_dir, f'{scenario}_{name}.png')
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)

    first = next(iter(runs.values()))
    t = first['t_s']
    # road-wheel angle (Figs. 6, 11)
    fig, ax = plt.subplots(figsize=(6, 3))
    for name, log in runs.items():
        c, ls = _STYLE.get(name, ('k', '-'))
        ax.plot(log['t_s'], np.degrees(log['delta_rad']), color=c, ls=ls, label=name)
    _fault_lines(ax, onsets)
    ax.set(xlabel='t (s)', ylabel='road-wheel angle (deg)', title=f'{scenario}: steering')
    ax.legend()
    save(fig, 'steering')
    # longitudinal speed (Figs. 8, 13)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(t, first['v_des_mps'] * 3.6, color='k', lw=1, label='desired')
    for name, log in runs.items():
        c, ls = _STYLE.get(name, ('k', '-'))
        ax.plot(log['t_s'], log['vx_mps'] * 3.6, color=c, ls=ls, label=name)
    _fault_lines(ax, onsets)
    ax.set(xlabel='t (s)', ylabel='vx (km/h)', title=f'{scenario}: longitudinal speed')
    ax.legend()
    save(fig, 'speed')
    # yaw rate (Figs. 9, 14)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(t, first['yaw_rate_score_ref_radps'], color='k', lw=1, label='reference')
    for name, log in runs.items():
        c, ls = _STYLE.get(name, ('k', '-'))
        ax.plot(log['t_s'], log['yaw_rate_radps'], color=c, ls=ls, label=name)
    _fault_lines(ax, onsets)
    ax.set(xlabel='t (s)', ylabel='yaw rate (rad/s)', title=f'{scenario}: yaw rate')
    ax.legend()
    save(fig, 'yaw_rate')
    # lateral velocity (Fig. 15)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name, log in runs.items():
        c, ls = _STYLE.get(name, ('k', '-'))
        ax.plot(log['t_s'], log['vy_mps'], color=c, ls=ls, label=name)
    _fault_lines(ax, onsets)
    ax.set(xlabel='t (s)', ylabel='vy (m/s)', title=f'{scenario}: lateral velocity')
    ax.legend()
    save(fig, 'lateral_velocity')
    # path (Figs. 10, 16, 17)
    fig, ax = plt.subplots(figsize=(7, 4))
    if reference is not None:
        ax.plot(reference['x_m'], reference['y_m'], color='k', lw=1, label='fault-free reference')
    for name, log in runs.items():
        c, ls = _STYLE.get(name, ('k', '-'))
        ax.plot(log['x_m'], log['y_m'], color=c, ls=ls, label=name)
    for (label, log), color in zip((lag_runs or {}).items(),
                                   ('tab:green', 'tab:purple', 'tab:brown', 'tab:olive')):
        ax.plot(log['x_m'], log['y_m'], lw=1.2, color=color, label=label)
    ax.set(xlabel='x (m)', ylabel='y (m)', title=f'{scenario}: path')
    ax.legend(fontsize=8)
    save(fig, 'path')
    # actual motor torques per wheel with zoom (Figs. 7, 12)
    for name, log in runs.items():
        fig, axes = plt.subplots(2, 1, figsize=(6.5, 5.5))
        for i, wheel in enumerate(WHEELS):
            for ax in axes:
                ax.plot(log['t_s'], log['torque_nm'][:, i], label=wheel)
        for ax in axes:
            _fault_lines(ax, onsets)
            ax.set(xlabel='t (s)', ylabel='motor torque (N m)')
        if onsets:
            t0 = onsets[0]
            axes[1].set_xlim(t0 - 0.5, t0 + 1.5)
            sel = (log['t_s'] > t0 - 0.5) & (log['t_s'] < t0 + 1.5)
            vals = log['torque_nm'][sel]
            if vals.size:
                axes[1].set_ylim(np.nanmin(vals) - 5, np.nanmax(vals) + 5)
        axes[0].set_title(f'{scenario}: actual motor torques ({name}); bottom: zoom',
                          fontsize=10)
        axes[0].legend(ncol=4, fontsize=8)
        save(fig, f'torques_{name}')
    return files


def plot_log(log: dict, summary: dict, out_dir: str, prefix: str | None = None) -> list[str]:
    """Figures of one run (in-process, graph or bag): speed, yaw rate, path, torques, diagnosis.

    Uses the columns the log has (closed_loop.run_scenario's names; the graph monitor and the
    bag report give the same names); fault onsets from ``summary['faults']`` and detections from
    ``summary['diagnosis']['detected']`` are marked.

    :return: the PNG paths written
    """
    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    name = prefix or f"{summary.get('scenario', 'run')}_{summary.get('controller', 'run')}"
    onsets = [f['onset_s'] for f in summary.get('faults', [])]
    detected = summary.get('diagnosis', {}).get('detected', [])
    t = np.asarray(log['t_s'], dtype=float)
    files = []

    def marks(ax):
        for k, t0 in enumerate(onsets):
            ax.axvline(t0, color='k', lw=0.9, ls='--', alpha=0.6,
                       label='fault onset' if k == 0 else None)
        for k, d in enumerate(detected):
            ax.axvline(d['time_s'], color='tab:red', lw=0.9, ls=':', alpha=0.8,
                       label='detected' if k == 0 else None)

    def save(fig, stem):
        path = os.path.join(out_dir, f'{name}_{stem}.png')
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)

    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    if 'v_des_mps' in log:
        axes[0].plot(t, np.asarray(log['v_des_mps']) * 3.6, 'k', lw=1, label='desired')
    axes[0].plot(t, np.asarray(log['vx_mps']) * 3.6, 'tab:blue', label='vx')
    axes[0].set(ylabel='speed (km/h)')
    if 'yaw_rate_score_ref_radps' in log:
        axes[1].plot(t, log['yaw_rate_score_ref_radps'], 'k', lw=1, label='reference')
    axes[1].plot(t, log['yaw_rate_radps'], 'tab:blue', label='yaw rate')
    axes[1].set(ylabel='yaw rate (rad/s)')
    axes[2].plot(t, np.degrees(np.asarray(log['delta_rad'], dtype=float)), 'tab:green',
                 label='road-wheel angle')
    axes[2].set(ylabel='steering (deg)', xlabel='t (s)')
    for ax in axes:
        marks(ax)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='best')
    axes[0].set_title(f"{summary.get('scenario', '')} ({summary.get('controller', '')}): "
                      'speed, yaw rate, steering', fontsize=10)
    save(fig, 'motion')

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(log['x_m'], log['y_m'], 'tab:blue', label='path')
    if onsets:
        k = int(np.searchsorted(t, onsets[0]))
        if k < len(t):
            ax.plot(log['x_m'][k], log['y_m'][k], 'kx', label='fault onset')
    lat = summary.get('tracking', {}).get('lateral_error_max_m')
    ax.set(xlabel='x (m)', ylabel='y (m)', title='path' + (
        f' (lateral error max {lat:.3f} m)' if lat is not None else ''))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, 'path')

    key = 'torque_nm' if 'torque_nm' in log else 'torque_cmd_nm'
    if key in log:
        fig, ax = plt.subplots(figsize=(7, 4))
        for i, wheel in enumerate(WHEELS):
            ax.plot(t, np.asarray(log[key])[:, i], label=wheel)
        marks(ax)
        ax.set(xlabel='t (s)', ylabel='motor torque (N m)', title='torque per wheel')
        ax.grid(alpha=0.3)
        ax.legend(ncol=3, fontsize=8)
        save(fig, 'torques')

    if 'k_hat' in log:
        fig, axes = plt.subplots(4, 1, figsize=(7, 10), sharex=True)
        panels = (('phi_nm', 'phi (N m)'), ('mu_hat', 'mu_hat (-)'), ('k_hat', 'k_hat (N m/unit)'),
                  ('e_k', 'e_k (-)'))
        for ax, (col, label) in zip(axes, panels):
            if col not in log:
                continue
            for i, wheel in enumerate(WHEELS):
                ax.plot(t, np.asarray(log[col], dtype=float)[:, i], label=wheel)
            if col == 'k_hat' and 'k_true' in log:
                for i in range(4):
                    ax.plot(t, np.asarray(log['k_true'])[:, i], 'k', lw=0.7, alpha=0.5,
                            label='true k' if i == 0 else None)
                finite = np.asarray(log['k_true'], dtype=float)
                top = np.nanmax(finite) if np.isfinite(finite).any() else 30.0
                ax.set_ylim(-0.2 * top, 1.6 * top)
            if col == 'e_k' and 'e_k_threshold' in log:
                thr = np.asarray(log['e_k_threshold'], dtype=float)
                for i in range(4):
                    ax.plot(t, thr[:, i], 'k:', lw=0.7, label='threshold' if i == 0 else None)
                ax.set_ylim(-0.2, 1.5)
            marks(ax)
            ax.set(ylabel=label)
            ax.grid(alpha=0.3)
            ax.legend(ncol=3, fontsize=7)
        axes[-1].set(xlabel='t (s)')
        axes[0].set_title('diagnosis estimates', fontsize=10)
        save(fig, 'diagnosis')
    return files
