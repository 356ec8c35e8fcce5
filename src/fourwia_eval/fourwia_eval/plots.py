"""PNG analogues of the paper's Figs. 6-17 from closed-loop logs (matplotlib, Agg backend)."""

from __future__ import annotations

import os

import numpy as np

from fourwia_model import WHEELS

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
    # (file, column, scale, y label, title, reference column or None, figure height)
    panels = (
        ('steering', 'delta_rad', 180.0 / np.pi, 'road-wheel angle (deg)', 'steering', None,
         3.0),                                                        # Figs. 6, 11
        ('speed', 'vx_mps', 3.6, 'vx (km/h)', 'longitudinal speed', ('v_des_mps', 'desired'),
         3.5),                                                        # Figs. 8, 13
        ('yaw_rate', 'yaw_rate_radps', 1.0, 'yaw rate (rad/s)', 'yaw rate',
         ('yaw_rate_score_ref_radps', 'reference'), 3.5),             # Figs. 9, 14
        ('lateral_velocity', 'vy_mps', 1.0, 'vy (m/s)', 'lateral velocity', None, 3.5),  # Fig. 15
    )
    for stem, col, scale, ylabel, title, ref, height in panels:
        fig, ax = plt.subplots(figsize=(6, height))
        if ref is not None:
            ax.plot(t, first[ref[0]] * scale, color='k', lw=1, label=ref[1])
        for name, log in runs.items():
            c, ls = _STYLE.get(name, ('k', '-'))
            ax.plot(log['t_s'], log[col] * scale, color=c, ls=ls, label=name)
        _fault_lines(ax, onsets)
        ax.set(xlabel='t (s)', ylabel=ylabel, title=f'{scenario}: {title}')
        ax.legend()
        save(fig, stem)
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


_WHEEL_COLORS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red')


def _col(log: dict, key: str, ncols: int | None = None) -> np.ndarray | None:
    """A log column as a float array (None if absent)."""
    if key not in log:
        return None
    arr = np.asarray(log[key], dtype=float)
    if ncols is not None and arr.ndim == 1:
        arr = arr.reshape(-1, ncols)
    return arr


def plot_log(log: dict, summary: dict, out_dir: str, prefix: str | None = None) -> list[str]:
    """Figures of one run (in-process, graph or bag): the paper's figure set for one run.

    Writes ``<prefix>_motion.png`` (longitudinal speed with the desired one, lateral velocity,
    yaw rate with the scoring reference, road-wheel angle), ``_path.png`` (path and lateral
    offset from the reference), ``_torques.png`` (actual motor torque per wheel, with a zoom on
    the first fault), ``_diagnosis.png`` (phi, mu_hat with the true friction), ``_gains.png``
    (k_hat per wheel with the true gain and the healthy band k0 (1 +- threshold), eq. 36) and
    ``_gain_error.png`` (e_k per wheel with +-threshold). Fault onsets (``summary['faults']``)
    and detections (``summary['diagnosis']['detected']``) are marked on every time axis.

    Uses the columns the log has (closed_loop.run_scenario's names; the graph monitor and the
    bag report give the same names).

    :param prefix: file name prefix (default ``<scenario>_<controller>``)
    :return: the PNG paths written
    """
    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    scenario = summary.get('scenario', 'run')
    controller = summary.get('controller', 'run')
    name = prefix or f'{scenario}_{controller}'
    faults = summary.get('faults', [])
    onsets = [f['onset_s'] for f in faults]
    detected = summary.get('diagnosis', {}).get('detected', [])
    t = np.asarray(log['t_s'], dtype=float)
    files = []
    tag = f'{scenario} ({controller})'

    def marks(ax, wheel: str | None = None):
        """Fault onsets (black dashed) and detections (red dotted); per wheel if given."""
        first = True
        for f in faults:
            if wheel is not None and f['wheel'] != wheel:
                continue
            ax.axvline(f['onset_s'], color='k', lw=1.0, ls='--', alpha=0.7,
                       label='fault onset' if first else None)
            first = False
        first = True
        for d in detected:
            if wheel is not None and d['wheel'] != wheel:
                continue
            ax.axvline(d['time_s'], color='tab:red', lw=1.0, ls=':', alpha=0.9,
                       label='detected' if first else None)
            first = False

    def fault_text() -> str:
        parts = [f"{f['wheel']} x{f['factor']:g} at {f['onset_s']:g} s" for f in faults]
        det = [f"{d['wheel']} at {d['time_s']:.3f} s" for d in detected]
        return ('faults: ' + (', '.join(parts) or 'none') + '; detected: '
                + (', '.join(det) or 'none'))

    def save(fig, stem):
        path = os.path.join(out_dir, f'{name}_{stem}.png')
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)

    # ------------------------------------------------------------ motion
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 10), sharex=True)
    v_des = _col(log, 'v_des_mps')
    if v_des is not None:
        axes[0].plot(t, v_des * 3.6, 'k', lw=1, label='desired')
    axes[0].plot(t, _col(log, 'vx_mps') * 3.6, 'tab:blue', label='vx (actual)')
    axes[0].set(ylabel='longitudinal speed vx (km/h)')
    vy = _col(log, 'vy_mps')
    if vy is not None:
        axes[1].plot(t, vy, 'tab:purple', label='vy (actual)')
        axes[1].axhline(0.0, color='k', lw=0.6, alpha=0.5)
    axes[1].set(ylabel='lateral velocity vy (m/s)')
    ref = _col(log, 'yaw_rate_score_ref_radps')
    if ref is not None:
        axes[2].plot(t, ref, 'k', lw=1, label='reference (scoring model)')
    axes[2].plot(t, _col(log, 'yaw_rate_radps'), 'tab:blue', label='yaw rate (actual)')
    axes[2].set(ylabel='yaw rate (rad/s)')
    axes[3].plot(t, np.degrees(_col(log, 'delta_rad')), 'tab:green', label='road-wheel angle')
    axes[3].set(ylabel='road-wheel angle (deg)', xlabel='time t (s)')
    for ax in axes:
        marks(ax)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='best')
    axes[0].set_title(f'{tag}: speeds, yaw rate, steering\n{fault_text()}', fontsize=10)
    save(fig, 'motion')

    # ------------------------------------------------------------ path
    offset = _col(log, 'lateral_offset_m')
    fig, axes = plt.subplots(2 if offset is not None else 1, 1,
                             figsize=(7.5, 7 if offset is not None else 4), squeeze=False)
    ax = axes[0, 0]
    x, y = _col(log, 'x_m'), _col(log, 'y_m')
    ax.plot(x, y, 'tab:blue', label='vehicle path')
    ax.plot(x[:1], y[:1], 'go', label='start')
    for k, t0 in enumerate(onsets):
        i = int(np.searchsorted(t, t0))
        if i < len(t):
            ax.plot(x[i], y[i], 'kx', ms=9, mew=2, label='fault onset' if k == 0 else None)
    for k, d in enumerate(detected):
        i = int(np.searchsorted(t, d['time_s']))
        if i < len(t):
            ax.plot(x[i], y[i], 'r+', ms=11, mew=2, label='detected' if k == 0 else None)
    lat = summary.get('tracking', {}).get('lateral_error_max_m')
    ax.set(xlabel='x (m)', ylabel='y (m)', title=f'{tag}: path' + (
        f' (lateral error max {lat:.3f} m)' if lat is not None else ''))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if offset is not None:
        ax = axes[1, 0]
        ax.plot(t, offset, 'tab:blue', label='lateral offset')
        ax.axhline(0.0, color='k', lw=0.6, alpha=0.5)
        marks(ax)
        ref_desc = summary.get('tracking', {}).get('reference_path', 'reference')
        ax.set(xlabel='time t (s)', ylabel='lateral offset (m)',
               title=f'offset from the reference path ({ref_desc})')
        ax.title.set_fontsize(9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    save(fig, 'path')

    # ------------------------------------------------------------ torques
    key = 'torque_nm' if 'torque_nm' in log else 'torque_cmd_nm'
    if key in log:
        torque = _col(log, key, 4)
        zoom = bool(onsets)
        fig, axes = plt.subplots(2 if zoom else 1, 1, figsize=(7.5, 7 if zoom else 4),
                                 squeeze=False)
        for ax in axes[:, 0]:
            for i, wheel in enumerate(WHEELS):
                ax.plot(t, torque[:, i], color=_WHEEL_COLORS[i], label=wheel)
            marks(ax)
            ax.set(xlabel='time t (s)', ylabel='motor torque (N m)')
            ax.grid(alpha=0.3)
        what = 'actual motor torque' if key == 'torque_nm' else 'commanded torque'
        axes[0, 0].set_title(f'{tag}: {what} per wheel', fontsize=10)
        axes[0, 0].legend(ncol=3, fontsize=8)
        if zoom:
            ax = axes[1, 0]
            t0 = onsets[0]
            ax.set_xlim(t0 - 0.5, t0 + 1.5)
            sel = (t > t0 - 0.5) & (t < t0 + 1.5)
            vals = torque[sel]
            if np.isfinite(vals).any():
                ax.set_ylim(np.nanmin(vals) - 5, np.nanmax(vals) + 5)
            ax.set_title(f'zoom on the first fault onset ({t0:g} s)', fontsize=9)
        save(fig, 'torques')

    # ------------------------------------------------------------ phi and mu_hat
    phi, mu_hat = _col(log, 'phi_nm', 4), _col(log, 'mu_hat', 4)
    if phi is not None or mu_hat is not None:
        fig, axes = plt.subplots(2, 1, figsize=(7.5, 7), sharex=True)
        if phi is not None:
            for i, wheel in enumerate(WHEELS):
                axes[0].plot(t, phi[:, i], color=_WHEEL_COLORS[i], label=wheel)
        axes[0].set(ylabel='observer term phi (N m)')
        axes[0].set_title(f'{tag}: adaptive observer term phi (eq. 17) and friction '
                          'estimate mu_hat (eq. 24)', fontsize=10)
        if mu_hat is not None:
            for i, wheel in enumerate(WHEELS):
                axes[1].plot(t, mu_hat[:, i], color=_WHEEL_COLORS[i], label=wheel)
        mu_true = _col(log, 'mu_true')
        if mu_true is None and summary.get('mu') is not None:
            mu_true = np.full_like(t, float(summary['mu']))
        if mu_true is not None:
            axes[1].plot(t, mu_true, 'k', lw=1.2, ls='--', label='true mu')
        axes[1].set(ylabel='friction estimate mu_hat (-)', xlabel='time t (s)')
        for ax in axes:
            marks(ax)
            ax.grid(alpha=0.3)
            ax.legend(ncol=3, fontsize=8)
        save(fig, 'diagnosis')

    # ------------------------------------------------------------ k_hat and e_k per wheel
    k_hat, e_k = _col(log, 'k_hat', 4), _col(log, 'e_k', 4)
    thr = _col(log, 'e_k_threshold', 4)
    k_true = _col(log, 'k_true', 4)
    if k_hat is not None:
        with np.errstate(invalid='ignore', divide='ignore'):
            k0_rows = k_hat / (1.0 + e_k) if e_k is not None else None
        finite = k0_rows[np.isfinite(k0_rows)] if k0_rows is not None else np.array([])
        k0 = float(np.median(finite)) if finite.size else None
        fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True, sharey=True)
        top = np.nanmax(k_true) if k_true is not None and np.isfinite(k_true).any() else (
            k0 or 30.0)
        for i, (ax, wheel) in enumerate(zip(axes.flat, WHEELS)):
            if k0 is not None and thr is not None:
                ax.fill_between(t, k0 * (1 - thr[:, i]), k0 * (1 + thr[:, i]), color='0.85',
                                label='healthy band k0(1 +- thr)')
            ax.plot(t, k_hat[:, i], color=_WHEEL_COLORS[i], label=f'k_hat {wheel}')
            if k_true is not None:
                ax.plot(t, k_true[:, i], 'k', lw=1.2, label='true k')
            marks(ax, wheel)
            ax.set_ylim(-0.2 * top, 1.6 * top)
            ax.set_title(f'wheel {wheel}', fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc='lower left')
        for ax in axes[:, 0]:
            ax.set_ylabel('control gain k (N m per unit)')
        for ax in axes[1, :]:
            ax.set_xlabel('time t (s)')
        fig.suptitle(f'{tag}: gain estimate k_hat (eq. 33) per wheel\n{fault_text()}',
                     fontsize=10)
        save(fig, 'gains')
    if e_k is not None:
        fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True, sharey=True)
        low = min(-1.1, float(np.nanmin(e_k)) - 0.1) if np.isfinite(e_k).any() else -1.1
        for i, (ax, wheel) in enumerate(zip(axes.flat, WHEELS)):
            ax.plot(t, e_k[:, i], color=_WHEEL_COLORS[i], label=f'e_k {wheel}')
            if thr is not None:
                ax.plot(t, thr[:, i], 'k:', lw=1.0, label='+- threshold (eq. 36)')
                ax.plot(t, -thr[:, i], 'k:', lw=1.0)
            ax.axhline(0.0, color='k', lw=0.6, alpha=0.5)
            marks(ax, wheel)
            ax.set_ylim(max(low, -1.5), 1.0)
            ax.set_title(f'wheel {wheel}', fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc='lower left')
        for ax in axes[:, 0]:
            ax.set_ylabel('normalised gain error e_k (-)')
        for ax in axes[1, :]:
            ax.set_xlabel('time t (s)')
        fig.suptitle(f'{tag}: e_k = (k_hat - k0)/k0 (eq. 34) against the threshold\n'
                     f'{fault_text()}', fontsize=10)
        save(fig, 'gain_error')
    return files


def plot_severity_sweep(rows: list[dict], path: str, limit_m: float | None = 0.2,
                        key: str = 'lateral_error_max_own_m') -> str:
    """Lateral error vs fault severity, one panel per scenario, one line per controller and
    wheel (fourwia_eval.sweeps.severity_sweep rows); hollow markers = fault not detected.

    :param path: PNG file to write (its directory is created)
    :param limit_m: a horizontal target line (None: none)
    :param key: 'lateral_error_max_own_m' (own fault-free path) or 'lateral_error_max_m'
    :return: path
    """
    plt = _plt()
    scenarios = list(dict.fromkeys(r['scenario'] for r in rows))
    fig, axes = plt.subplots(1, len(scenarios), figsize=(5.5 * len(scenarios), 4.2),
                             squeeze=False)
    markers = {'fl': 'o', 'fr': 's', 'rl': '^', 'rr': 'D'}
    for ax, scenario in zip(axes[0], scenarios):
        sel = [r for r in rows if r['scenario'] == scenario]
        for controller in dict.fromkeys(r['controller'] for r in sel):
            colour, ls = _STYLE.get(controller, ('k', '-'))
            for wheel in dict.fromkeys(r['wheel'] for r in sel):
                pts = sorted((r for r in sel if r['controller'] == controller
                              and r['wheel'] == wheel), key=lambda r: -r['factor'])
                f = np.array([r['factor'] for r in pts])
                e = np.array([max(r[key], 1e-4) for r in pts])
                det = np.array([r['detected'] for r in pts], dtype=bool)
                m = markers.get(wheel, 'o')
                ax.plot(f, e, color=colour, ls=ls, lw=1, marker=m, mfc='none', ms=5,
                        label=f'{controller} {wheel}')
                ax.plot(f[det], e[det], m, color=colour, ms=5)
        if limit_m is not None:
            ax.axhline(limit_m, color='k', lw=0.8, ls='--', alpha=0.6)
        ax.set_yscale('log')
        ax.invert_xaxis()
        ax.set(xlabel='motor gain factor (1 = healthy)', ylabel=f'{key} (m)',
               title=f'{scenario}: lateral error vs severity')
        ax.grid(True, which='both', alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
