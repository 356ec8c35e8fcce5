"""Campaign files: the axes of a fault campaign and their expansion into runs.

A campaign YAML (``campaigns/*.yaml``)::

    name: smoke
    seed: 14                 # seeds every random draw (same file + seed = same runs)
    duration_s: 6.0          # optional: every run this long (else each scenario's own)
    blocks:                  # the runs are the union of the blocks' runs (duplicates once)
      - name: faults
        sample: random       # 'grid': cartesian product of the list axes; 'random': draws
        runs: 40             # random only: number of draws
        cross: [controller]  # random only: list axes crossed per draw instead of drawn
        axes:
          scenario: [j-turn, lane-change]
          controller: [ftc, no-reconfig, open-loop]
          fault_wheel: [fl, fr, rl, rr]        # 'none' = healthy
          severity: {uniform: [0.2, 1.0]}      # lost fraction of the gain: factor = 1 - severity
          onset_s: {uniform: [1.5, 4.0]}
          mu: {uniform: [0.4, 1.0]}            # null = the scenario's friction
          speed_scale: [0.8, 1.0, 1.2]         # scenario speeds times this
          tire_mismatch: [none, 'B=0.9,D=0.95']  # plant tire scale factors (--plant-tire)
          seed: {randint: [0, 9999]}           # sensor-noise seed

An axis value is a scalar, a list (grid: crossed; random: drawn uniformly) or a distribution:
``{uniform: [lo, hi]}``, ``{randint: [lo, hi]}`` (inclusive), ``{choice: [a, b, ...]}``. In a
grid block a distribution is drawn once per grid point. Drawn floats are rounded (3 decimals)
so that each run's ``scripts/simulate.py`` arguments are short and reproduce it exactly.

A run is a plain dict of the axes (:data:`RUN_FIELDS`); its key is a hash of them, so a
campaign killed half-way resumes by skipping the keys its store already holds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import hashlib
import itertools
import json
import math
import os
import shlex
from typing import Any

import numpy as np
import yaml

from fourwia_ftc.config import MODES
from fourwia_model import WHEELS
from fourwia_model.params import config_dir
from fourwia_plant.scenarios import load_scenario

AXES = ('scenario', 'controller', 'fault_wheel', 'severity', 'onset_s', 'mu', 'speed_scale',
        'tire_mismatch', 'seed', 'duration_s')
"""Axis names a block may set (duration_s also campaign-wide)."""
RUN_FIELDS = AXES
DEFAULTS = {'scenario': 'j-turn', 'controller': 'ftc', 'fault_wheel': 'none', 'severity': 0.0,
            'onset_s': 2.3, 'mu': None, 'speed_scale': 1.0, 'tire_mismatch': 'none', 'seed': 0,
            'duration_s': None}
_FLOAT_AXES = {'severity', 'onset_s', 'mu', 'speed_scale', 'duration_s'}
_DECIMALS = 3


class CampaignError(ValueError):
    """A campaign file that cannot be run (the message says where and why)."""


@dataclass
class Block:
    """One block of a campaign."""

    name: str
    sample: str
    axes: dict[str, Any]
    runs: int = 0
    cross: tuple[str, ...] = ()
    repeat: int = 1


@dataclass
class Campaign:
    """A parsed campaign file."""

    name: str
    seed: int
    blocks: list[Block]
    duration_s: float | None = None
    text: str = ''
    path: str = ''
    runs: list[dict] = field(default_factory=list)


def _is_dist(value: Any) -> bool:
    return isinstance(value, dict) and len(value) == 1 and next(iter(value)) in (
        'uniform', 'randint', 'choice')


def _check_dist(where: str, value: dict) -> None:
    kind, arg = next(iter(value.items()))
    if not isinstance(arg, list) or not arg:
        raise CampaignError(f'{where}: {kind} needs a list, got {arg!r}')
    if kind in ('uniform', 'randint'):
        if len(arg) != 2 or not all(isinstance(a, (int, float)) for a in arg) \
                or not arg[0] <= arg[1]:
            raise CampaignError(f'{where}: {kind} needs [lo, hi] with lo <= hi, got {arg!r}')


def campaign_path(name_or_path: str) -> str:
    """A campaign file path: the path itself if it exists, else the packaged campaign of that
    name (``config/campaigns/NAME.yaml`` of fourwia_eval: smoke, standard, thresholds), from
    the source tree this module runs from, else the installed share."""
    if os.path.exists(name_or_path):
        return name_or_path
    here = os.path.dirname(os.path.realpath(__file__))
    for folder in (os.path.join(here, '..', '..', 'config'), config_dir('fourwia_eval')):
        packaged = os.path.join(folder, 'campaigns', f'{name_or_path}.yaml')
        if os.path.exists(packaged):
            return os.path.normpath(packaged)
    return name_or_path


def load_campaign(path: str) -> Campaign:
    """Read and check a campaign file (or a packaged campaign by name), and expand it.

    :raises CampaignError: on a malformed file, an unknown axis or a bad value
    :raises OSError: the file cannot be read
    """
    path = campaign_path(path)
    with open(path, encoding='utf-8') as fh:
        text = fh.read()
    return parse_campaign(text, path)


def parse_campaign(text: str, path: str = '<text>') -> Campaign:
    """Parse campaign YAML text (see the module docstring) and expand it."""
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise CampaignError(f'{path}: not YAML: {err}') from None
    if not isinstance(doc, dict):
        raise CampaignError(f'{path}: the top level must be a mapping')
    unknown = set(doc) - {'name', 'seed', 'duration_s', 'blocks', 'description'}
    if unknown:
        raise CampaignError(f'{path}: unknown keys {sorted(unknown)}')
    name = doc.get('name')
    if not isinstance(name, str) or not name:
        raise CampaignError(f'{path}: needs a name')
    seed = doc.get('seed', 0)
    if not isinstance(seed, int) or seed < 0:
        raise CampaignError(f'{path}: seed must be an integer >= 0, got {seed!r}')
    duration = doc.get('duration_s')
    if duration is not None and not (isinstance(duration, (int, float)) and duration > 0):
        raise CampaignError(f'{path}: duration_s must be > 0, got {duration!r}')
    blocks_doc = doc.get('blocks')
    if not isinstance(blocks_doc, list) or not blocks_doc:
        raise CampaignError(f'{path}: needs a non-empty list of blocks')
    blocks = []
    for i, b in enumerate(blocks_doc):
        where = f'{path}: block {i}'
        if not isinstance(b, dict):
            raise CampaignError(f'{where}: must be a mapping')
        bad = set(b) - {'name', 'sample', 'runs', 'cross', 'repeat', 'axes'}
        if bad:
            raise CampaignError(f'{where}: unknown keys {sorted(bad)}')
        sample = b.get('sample', 'grid')
        if sample not in ('grid', 'random'):
            raise CampaignError(f"{where}: sample must be 'grid' or 'random', got {sample!r}")
        axes = b.get('axes') or {}
        if not isinstance(axes, dict):
            raise CampaignError(f'{where}: axes must be a mapping')
        bad = set(axes) - set(AXES)
        if bad:
            raise CampaignError(f'{where}: unknown axes {sorted(bad)}; known: {list(AXES)}')
        for axis, value in axes.items():
            if _is_dist(value):
                _check_dist(f'{where}: {axis}', value)
            elif isinstance(value, list) and not value:
                raise CampaignError(f'{where}: {axis} is an empty list')
        runs = b.get('runs', 0)
        if sample == 'random' and not (isinstance(runs, int) and runs > 0):
            raise CampaignError(f'{where}: a random block needs runs > 0')
        cross = tuple(b.get('cross') or ())
        for axis in cross:
            if axis not in axes or not isinstance(axes[axis], list):
                raise CampaignError(f'{where}: cross axis {axis!r} must be a list axis')
        repeat = b.get('repeat', 1)
        if not (isinstance(repeat, int) and repeat >= 1):
            raise CampaignError(f'{where}: repeat must be an integer >= 1')
        blocks.append(Block(str(b.get('name', f'block{i}')), sample, axes, runs, cross, repeat))
    camp = Campaign(name, seed, blocks, None if duration is None else float(duration), text,
                    path)
    camp.runs = expand(camp)
    return camp


def _draw(rng: np.random.Generator, value: Any) -> Any:
    if _is_dist(value):
        kind, arg = next(iter(value.items()))
        if kind == 'uniform':
            return round(float(rng.uniform(arg[0], arg[1])), _DECIMALS)
        if kind == 'randint':
            return int(rng.integers(int(arg[0]), int(arg[1]) + 1))
        return arg[int(rng.integers(len(arg)))]
    if isinstance(value, list):
        return value[int(rng.integers(len(value)))]
    return value


def expand(camp: Campaign) -> list[dict]:
    """The campaign's runs, in a fixed order, each a normalised run dict with its key.

    :raises CampaignError: a run with a bad value (the message names the block)
    """
    out: list[dict] = []
    seen: set[str] = set()
    for bi, block in enumerate(camp.blocks):
        rng = np.random.default_rng(np.random.SeedSequence([camp.seed, bi]))
        points: list[dict] = []
        if block.sample == 'grid':
            lists = {a: v for a, v in block.axes.items() if isinstance(v, list)}
            names = list(lists)
            for _ in range(block.repeat):
                for combo in itertools.product(*(lists[a] for a in names)):
                    point = dict(zip(names, combo))
                    for a, v in block.axes.items():
                        if a not in lists:
                            point[a] = _draw(rng, v)
                    points.append(point)
        else:
            crossed = list(itertools.product(*(block.axes[a] for a in block.cross)))
            for _ in range(block.runs):
                draw = {a: _draw(rng, v) for a, v in block.axes.items() if a not in block.cross}
                for combo in crossed:
                    points.append({**draw, **dict(zip(block.cross, combo))})
        for point in points:
            run = normalise_run(point, camp.duration_s, f'{camp.path}: block {block.name}')
            if run['key'] in seen:
                continue
            seen.add(run['key'])
            run['block'] = block.name
            out.append(run)
    return out


def normalise_run(point: dict, duration_s: float | None = None, where: str = 'run') -> dict:
    """A run dict with every axis, checked, healthy runs in one form, and its key."""
    run = {**DEFAULTS, **({'duration_s': duration_s} if duration_s is not None else {}),
           **point}
    for a in _FLOAT_AXES:
        if run[a] is not None:
            if isinstance(run[a], bool) or not isinstance(run[a], (int, float)) \
                    or not math.isfinite(run[a]):
                raise CampaignError(f'{where}: {a} must be a number, got {run[a]!r}')
            run[a] = float(run[a])
    run['seed'] = int(run['seed'])
    run['scenario'] = str(run['scenario'])
    try:
        load_scenario(run['scenario'])
    except (ValueError, FileNotFoundError, OSError) as err:
        raise CampaignError(f'{where}: scenario {run["scenario"]!r}: {err}') from None
    if run['controller'] not in MODES:
        raise CampaignError(f'{where}: controller must be one of {MODES}')
    wheel = str(run['fault_wheel']).lower()
    if wheel not in (*WHEELS, 'none'):
        raise CampaignError(f'{where}: fault_wheel must be one of {WHEELS} or none')
    if not 0.0 <= run['severity'] <= 1.0:
        raise CampaignError(f'{where}: severity must be in [0, 1], got {run["severity"]}')
    if run['mu'] is not None and not 0.0 < run['mu'] <= 2.0:
        raise CampaignError(f'{where}: mu must be in (0, 2], got {run["mu"]}')
    if not run['speed_scale'] > 0.0:
        raise CampaignError(f'{where}: speed_scale must be > 0')
    if run['duration_s'] is not None and not run['duration_s'] > 0.0:
        raise CampaignError(f'{where}: duration_s must be > 0')
    tire = str(run['tire_mismatch']).strip() or 'none'
    run['tire_mismatch'] = 'none' if tire.lower() in ('none', '1', '') else tire
    if wheel == 'none' or run['severity'] == 0.0:
        wheel, run['severity'], run['onset_s'] = 'none', 0.0, None
    run['fault_wheel'] = wheel
    run = {a: run[a] for a in RUN_FIELDS}
    run['key'] = run_key(run)
    return run


def run_key(run: dict) -> str:
    """16 hex digits identifying a run by its axes (the store's primary key)."""
    text = json.dumps({a: run[a] for a in RUN_FIELDS}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def fault_factor(run: dict) -> float | None:
    """Remaining gain fraction of the faulty wheel (None: healthy)."""
    if run['fault_wheel'] == 'none':
        return None
    return round(1.0 - run['severity'], 9)


def fault_strings(run: dict) -> list[str]:
    """The run's ``--fault`` strings (['none'] when healthy)."""
    factor = fault_factor(run)
    if factor is None:
        return ['none']
    return [f'{run["fault_wheel"]}:{factor!r}@{run["onset_s"]!r}']


def simulate_argv(run: dict) -> list[str]:
    """The ``scripts/simulate.py`` arguments that reproduce the run."""
    argv = ['--scenario', run['scenario'], '--controller', run['controller']]
    for f in fault_strings(run):
        argv += ['--fault', f]
    if run['mu'] is not None:
        argv += ['--mu', repr(run['mu'])]
    if run['duration_s'] is not None:
        argv += ['--duration', repr(run['duration_s'])]
    if run['speed_scale'] != 1.0:
        argv += ['--speed-scale', repr(run['speed_scale'])]
    if run['tire_mismatch'] != 'none':
        argv += ['--plant-tire', run['tire_mismatch']]
    argv += ['--seed', str(run['seed'])]
    return argv


def simulate_args(run: dict) -> str:
    """:func:`simulate_argv` as one shell-quoted string (the store's ``simulate_args``)."""
    return shlex.join(simulate_argv(run))


def group_key(run: dict) -> tuple:
    """Runs sharing this share the fault-free reference path (one task runs them together)."""
    return (run['scenario'], run['mu'], run['duration_s'], run['speed_scale'],
            run['tire_mismatch'], run['seed'])


def group_runs(runs: list[dict], max_group: int = 8) -> list[list[dict]]:
    """Tasks: runs grouped by :func:`group_key` (healthy ftc first, so it is the reference of
    the rest in the worker's cache), at most max_group per task."""
    groups: dict[tuple, list[dict]] = {}
    for run in runs:
        groups.setdefault(group_key(run), []).append(run)
    out = []
    for members in groups.values():
        members.sort(key=lambda r: (r['fault_wheel'] != 'none' or r['controller'] != 'ftc'))
        for i in range(0, len(members), max_group):
            out.append(members[i:i + max_group])
    return out
