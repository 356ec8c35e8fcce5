"""The house rules: which fourwia package may import which, checked two ways.

Statically, every import statement of every module under src/<pkg>/<pkg>/ (function-local ones
included: a lazy import is still a dependency) against the allowed arrows, plus the module and
package import graphs checked for circles. Dynamically, each onboard node and core module is
imported in a fresh interpreter and `sys.modules` is inspected, so an indirect import through a
third module is caught too. `test_rules_catch_a_violation` shows the static check failing on a
tree that breaks each rule.
"""

from __future__ import annotations

import ast
import json
import os
from pathlib import Path
import subprocess
import sys

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'

# package -> the fourwia packages it may import (besides itself)
ALLOWED = {
    'fourwia_model': set(),
    'fourwia_ros': {'fourwia_model', 'fourwia_msgs'},
    'fourwia_diagnosis': {'fourwia_model', 'fourwia_ros', 'fourwia_msgs'},
    'fourwia_ftc': {'fourwia_model', 'fourwia_ros', 'fourwia_msgs'},
    'fourwia_plant': {'fourwia_model', 'fourwia_ros', 'fourwia_msgs', 'fourwia_can'},
    'fourwia_can': {'fourwia_model', 'fourwia_ros', 'fourwia_msgs'},
    'fourwia_eval': {'fourwia_model', 'fourwia_plant', 'fourwia_diagnosis', 'fourwia_ftc'},
    'fourwia_bringup': {'fourwia_model', 'fourwia_ros', 'fourwia_msgs', 'fourwia_plant',
                        'fourwia_diagnosis', 'fourwia_ftc', 'fourwia_eval'},
}
# Packages whose non-node modules are pure algorithm code: no rclpy, no messages, no glue.
PURE_CORES = ('fourwia_model', 'fourwia_diagnosis', 'fourwia_ftc', 'fourwia_plant', 'fourwia_eval',
              'fourwia_can')
ROS_ROOTS = {'rclpy', 'builtin_interfaces', 'rcl_interfaces', 'rosgraph_msgs', 'fourwia_ros'}


def is_ros_module(name: str) -> bool:
    """True for rclpy, any message package and the glue package."""
    root = name.split('.')[0]
    return root in ROS_ROOTS or root.endswith('_msgs') or root.endswith('_srvs')


def module_name(pkg_dir: Path, path: Path) -> str:
    rel = path.relative_to(pkg_dir.parent).with_suffix('')
    parts = list(rel.parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def imports_of(path: Path, name: str) -> list[tuple[str, int, bool]]:
    """Every module an import statement of the file names, relative imports resolved:
    (module, line, named) with named True for `from pkg import name`, which may be a module."""
    tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((alias.name, node.lineno, False) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                target = '.'.join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ''
            out.append((target, node.lineno, False))
            # `from pkg import submodule` names a module too
            out.extend((f'{target}.{alias.name}', node.lineno, True) for alias in node.names)
    return out


def scan(src: Path) -> dict[str, dict]:
    """module name -> {'package', 'path', 'imports': [(module, line, named)]} per module."""
    modules: dict[str, dict] = {}
    for pkg in sorted(p.name for p in src.iterdir() if (p / p.name).is_dir()):
        pkg_dir = src / pkg / pkg
        for path in sorted(pkg_dir.rglob('*.py')):
            name = module_name(pkg_dir, path)
            modules[name] = {'package': pkg, 'path': path, 'imports': imports_of(path, name)}
    return modules


def violations(src: Path) -> list[str]:
    """Every broken rule in the tree under src, one line each (empty: the house is in order)."""
    modules = scan(src)
    problems = []
    for name, info in modules.items():
        pkg = info['package']
        allowed = ALLOWED.get(pkg)
        node_module = name.rsplit('.', 1)[-1].endswith('_node')
        for target, line, named in info['imports']:
            if named:
                continue  # reported through the `from` module itself
            root = target.split('.')[0]
            where = f'{info["path"].relative_to(src)}:{line}'
            if allowed is not None and root.startswith('fourwia_') and root != pkg \
                    and root not in allowed:
                problems.append(f'{where}: {pkg} imports {target}')
            if pkg == 'fourwia_model' and is_ros_module(target):
                problems.append(f'{where}: fourwia_model imports {target} (no rclpy / messages)')
            elif pkg in PURE_CORES and not node_module and is_ros_module(target):
                problems.append(f'{where}: core module {name} imports {target} '
                                '(only *_node.py modules touch ROS)')
    problems.extend(circles(modules))
    return problems


def _edges(modules: dict[str, dict], level: str) -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for name, info in modules.items():
        src_key = info['package'] if level == 'package' else name
        out = graph.setdefault(src_key, set())
        for target, _, _ in info['imports']:
            if target in modules:
                dst = modules[target]['package'] if level == 'package' else target
                if dst != src_key:
                    out.add(dst)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one member (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def circles(modules: dict[str, dict]) -> list[str]:
    """Import circles between packages and between modules (a package's __init__ re-exporting
    its own modules is not a circle: edges into one's own package __init__ are ignored)."""
    packages = _cycles(_edges(modules, 'package'))
    out = [f'package import circle: {" <-> ".join(c)}' for c in packages]
    graph = _edges(modules, 'module')
    for name, info in modules.items():
        # module -> its own package's __init__ is how Python loads it, not a dependency
        graph[name] = {t for t in graph[name]
                       if not (t == info['package'] and modules[t]['path'].name == '__init__.py'
                               and name.startswith(t + '.'))}
    out += [f'module import circle: {" <-> ".join(c)}' for c in _cycles(graph)]
    return out


def test_the_house_rules_hold():
    problems = violations(SRC)
    assert not problems, 'import rules broken:\n' + '\n'.join(problems)


def test_every_package_is_known():
    packages = {p.name for p in SRC.iterdir() if (p / p.name).is_dir()}
    assert packages == set(ALLOWED), f'unknown packages: {packages ^ set(ALLOWED)}'


def _write(root: Path, rel: str, text: str) -> None:
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding='utf-8')


def test_rules_catch_a_violation(tmp_path):
    """A tree breaking each rule once: every break is reported, with file and line."""
    for pkg in ALLOWED:
        _write(tmp_path, f'{pkg}/{pkg}/__init__.py', '')
    _write(tmp_path, 'fourwia_ftc/fourwia_ftc/core.py',
           'import math\n\ndef f():\n    from fourwia_diagnosis.estimator import X\n')
    _write(tmp_path, 'fourwia_diagnosis/fourwia_diagnosis/estimator.py',
           'from fourwia_plant.sim import PlantSim\n')
    _write(tmp_path, 'fourwia_model/fourwia_model/tire.py', 'from sensor_msgs.msg import Imu\n')
    _write(tmp_path, 'fourwia_ros/fourwia_ros/base.py', 'import fourwia_eval.closed_loop\n')
    _write(tmp_path, 'fourwia_plant/fourwia_plant/sim.py', 'import rclpy\n')
    _write(tmp_path, 'fourwia_plant/fourwia_plant/plant_node.py', 'import rclpy\n')  # allowed
    _write(tmp_path, 'fourwia_eval/fourwia_eval/a.py', 'from fourwia_eval import b\n')
    _write(tmp_path, 'fourwia_eval/fourwia_eval/b.py', 'from . import a\n')
    problems = '\n'.join(violations(tmp_path))
    assert 'fourwia_ftc/fourwia_ftc/core.py:4: fourwia_ftc imports fourwia_diagnosis' in problems
    assert 'estimator.py:1: fourwia_diagnosis imports fourwia_plant.sim' in problems
    assert 'tire.py:1: fourwia_model imports sensor_msgs.msg' in problems
    assert 'base.py:1: fourwia_ros imports fourwia_eval.closed_loop' in problems
    assert 'sim.py:1: core module fourwia_plant.sim imports rclpy' in problems
    assert 'plant_node.py' not in problems
    assert 'module import circle: fourwia_eval.a <-> fourwia_eval.b' in problems
    assert len(violations(tmp_path)) == 6


ONBOARD_MODULES = {
    # module: forbidden prefixes in sys.modules after importing it alone
    'fourwia_ftc.controller_node': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup',
                                    'fourwia_diagnosis'),
    'fourwia_ftc.controller': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup',
                               'fourwia_diagnosis', 'rclpy'),
    'fourwia_diagnosis.diagnosis_node': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup',
                                         'fourwia_ftc'),
    'fourwia_diagnosis.estimator': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup',
                                    'fourwia_ftc', 'rclpy'),
    'fourwia_ros.base_node': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup',
                              'fourwia_ftc', 'fourwia_diagnosis'),
    'fourwia_ros.messages': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup',
                             'fourwia_ftc', 'fourwia_diagnosis'),
    'fourwia_ros.gate': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup', 'fourwia_ftc',
                         'fourwia_diagnosis', 'rclpy'),
    'fourwia_ros.run': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup', 'fourwia_ftc',
                        'fourwia_diagnosis'),
    'fourwia_plant.plant_node': ('fourwia_eval', 'fourwia_bringup', 'fourwia_ftc',
                                 'fourwia_diagnosis'),
    'fourwia_can.can_bridge_node': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup',
                                    'fourwia_ftc', 'fourwia_diagnosis'),
    'fourwia_can.receiver': ('fourwia_plant', 'fourwia_eval', 'fourwia_bringup', 'fourwia_ftc',
                             'fourwia_diagnosis', 'fourwia_ros', 'rclpy'),
    'fourwia_model.kinematics': ('fourwia_', 'rclpy', 'sensor_msgs', 'std_msgs'),
    'fourwia_model.contracts': ('fourwia_', 'rclpy', 'sensor_msgs', 'std_msgs'),
}


@pytest.mark.parametrize('module', sorted(ONBOARD_MODULES))
def test_onboard_module_loads_no_simulator(module):
    code = (f'import importlib, json, sys; importlib.import_module({module!r}); '
            'print(json.dumps(sorted(sys.modules)))')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, env=dict(os.environ, PYTHONDONTWRITEBYTECODE='1'))
    assert done.returncode == 0, done.stderr
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    own = module.split('.')[0]
    bad = sorted(m for m in loaded for prefix in ONBOARD_MODULES[module]
                 if m.startswith(prefix) and not m.startswith(own))
    assert not bad, f'importing {module} loads {bad}'


# Python import root -> the package.xml key that provides it (rosdep names where they exist).
THIRD_PARTY_KEYS = {
    'numpy': 'python3-numpy', 'yaml': 'python3-yaml', 'osqp': 'python3-osqp',
    'matplotlib': 'python3-matplotlib', 'scipy': 'python3-scipy', 'mcap': 'python3-mcap',
    'mcap_ros2': 'python3-mcap-ros2-support', 'can': 'python3-can',
    'cantools': 'python3-cantools', 'foxglove': 'python3-foxglove-sdk',
    'dask': 'python3-dask', 'distributed': 'python3-distributed', 'setuptools': None,
}


def declared_depends(package_xml: Path) -> set[str]:
    import xml.etree.ElementTree as ET

    root = ET.parse(package_xml).getroot()
    tags = ('depend', 'exec_depend', 'build_export_depend')
    return {el.text.strip() for tag in tags for el in root.iter(tag) if el.text}


def needed_depends(modules: dict[str, dict], pkg: str) -> dict[str, str]:
    """package.xml key -> one place that needs it, from the imports of the package's modules."""
    need: dict[str, str] = {}
    for info in modules.values():
        if info['package'] != pkg:
            continue
        for target, line, named in info['imports']:
            root = target.split('.')[0]
            if named or not root or root == pkg or root in sys.stdlib_module_names:
                continue
            key = THIRD_PARTY_KEYS.get(root, root)
            if key is not None:
                need.setdefault(key, f'{info["path"].relative_to(SRC)}:{line}')
    return need


# Packages that start other packages' node executables through the ament index (a run-time
# dependency without an import).
STARTS_EXECUTABLES = {'fourwia_bringup'}


@pytest.mark.parametrize('pkg', sorted(ALLOWED))
def test_package_xml_declares_what_the_code_imports(pkg):
    modules = scan(SRC)
    declared = declared_depends(SRC / pkg / 'package.xml')
    missing = {k: v for k, v in needed_depends(modules, pkg).items() if k not in declared}
    assert not missing, f'{pkg}/package.xml lacks exec_depend for: {missing}'
    if pkg in STARTS_EXECUTABLES:
        return  # it also depends on the packages whose node executables it starts
    stale = {d for d in declared if d.startswith('fourwia_')} - set(needed_depends(modules, pkg))
    assert not stale, f'{pkg}/package.xml declares fourwia packages it never imports: {stale}'
