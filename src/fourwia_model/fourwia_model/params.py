"""Vehicle parameters (paper Table 1 plus documented assumptions) and the parameter-file loader.

Every YAML file under a package's ``config/`` is a ROS 2 parameter file with one section,
``/**: ros__parameters: {...}``. :func:`read_param_file` is the one loader: it flattens that
section to a plain dict with dotted keys, which is what the pure cores consume and what the nodes
declare as their parameter defaults. Given to a node with ``--ros-args --params-file``, a ``/**``
file reaches that node whatever its name or namespace (one node per process, so a file goes only
to its own node).
"""

from dataclasses import dataclass, fields, replace
import math
import os
from typing import Any, Dict

import yaml

_PACKAGE = 'fourwia_model'
#: The only section key of a fourwia parameter file.
WILDCARD_SECTION = '/**'


def config_dir(package: str = _PACKAGE) -> str:
    """Return the directory holding a package's config files.

    Installed (found by ament_index_python on ``AMENT_PREFIX_PATH``): ``<share>/<package>/config``.
    Not installed (ament_index_python absent, ``AMENT_PREFIX_PATH`` unset, or the package not on
    it): the source tree ``src/<package>/config`` beside this package's source folder.

    :param package: ROS package name.
    :returns: absolute path of the config directory.
    """
    share = _installed_share(package)
    if share is not None:
        return os.path.join(share, 'config')
    src_root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.realpath(__file__))))
    return os.path.join(src_root, package, 'config')


def _installed_share(package: str) -> str | None:
    """Share directory of an installed package; None when it is not installed."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # no ament index at all: source-tree use
        return None
    if not os.environ.get('AMENT_PREFIX_PATH'):
        return None
    try:
        return get_package_share_directory(package, print_warning=False)
    except PackageNotFoundError:
        return None


def _flatten(prefix: str, value: Any, out: Dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, sub in value.items():
            _flatten(f'{prefix}.{key}' if prefix else str(key), sub, out)
    else:
        out[prefix] = value


def read_param_file(path: str) -> Dict[str, Any]:
    """Read a fourwia ROS 2 parameter file into one flat dict with dotted keys.

    The file must hold exactly one section, ``/**``, with a ``ros__parameters`` mapping. A
    section keyed by a node name (``/controller_node:``) is refused: ROS applies it only to a
    node of that exact name, so it stops applying once the node is namespaced or renamed, and
    the pure cores (which have no node name) could not tell whether it applies.

    :param path: YAML file path.
    :returns: flat dict, e.g. {'vehicle.m_sprung_kg': 600.0, ...}.
    :raises ValueError: the file is not a ROS parameter file, has a section other than ``/**``
        or lacks ``ros__parameters`` (the message names the file and says why).
    """
    with open(path, encoding='utf-8') as handle:
        doc = yaml.safe_load(handle)
    if not isinstance(doc, dict):
        raise ValueError(f'{path}: not a ROS parameter file (the top level must be a mapping '
                         f"with one section '{WILDCARD_SECTION}:' holding ros__parameters)")
    for key, section in doc.items():
        if key == WILDCARD_SECTION:
            continue
        if isinstance(section, dict) and 'ros__parameters' in section:
            raise ValueError(f'{path}: section {key!r} is keyed by a node name; fourwia '
                             f"parameter files are keyed '{WILDCARD_SECTION}:' only (a node-name "
                             'key stops applying once the node is namespaced; each file goes to '
                             'its own node)')
        raise ValueError(f'{path}: not a ROS parameter file: top-level key {key!r} is not a '
                         f"node section with ros__parameters (expected one '{WILDCARD_SECTION}:' "
                         'section)')
    if WILDCARD_SECTION not in doc:
        raise ValueError(f"{path}: no '{WILDCARD_SECTION}:' section with ros__parameters")
    section = doc[WILDCARD_SECTION]
    if not isinstance(section, dict) or 'ros__parameters' not in section:
        raise ValueError(f"{path}: section '{WILDCARD_SECTION}' has no ros__parameters")
    if set(section) != {'ros__parameters'}:
        raise ValueError(f"{path}: section '{WILDCARD_SECTION}' holds "
                         f"{sorted(k for k in section if k != 'ros__parameters')} beside "
                         'ros__parameters')
    params = section['ros__parameters']
    if not isinstance(params, dict):
        raise ValueError(f'{path}: ros__parameters must be a mapping of parameter names, '
                         f'got {params!r}')
    out: Dict[str, Any] = {}
    _flatten('', params, out)
    return out


@dataclass(frozen=True)
class VehicleParams:
    """Vehicle parameters (SI). Defaults are the values of config/vehicle.yaml; see it for sources.

    :param m_sprung_kg: sprung mass (Table 1).
    :param m_unsprung_kg: unsprung mass per corner (Table 1).
    :param i_z_kgm2: yaw inertia.
    :param i_w_kgm2: wheel spin inertia (Table 1).
    :param r_eff_m: effective rolling radius (Table 1).
    :param l_s_m: half track (Table 1).
    :param l_f_m: CG to front axle (Table 1).
    :param l_r_m: CG to rear axle (Table 1).
    :param h_cg_m: CG height.
    :param k0: nominal motor gain, T = k*u (eq. 4).
    :param aero_drag_coeff: c in F_drag = c*vx^2 (N s^2/m^2).
    :param roll_a: rolling-resistance constant term (eq. 12).
    :param roll_b: rolling-resistance speed term (eq. 12), s^2/m^2.
    :param u_min: lower control-signal limit.
    :param u_max: upper control-signal limit (torque limit = k0*u_max).
    :param motor_tau_s: first-order motor torque time constant (0 = instantaneous).
    :param g_mps2: gravity.
    :param lat_transfer_front_share: share of lateral load transfer on the front axle.
    """

    m_sprung_kg: float = 600.0
    m_unsprung_kg: float = 45.0
    i_z_kgm2: float = 590.0
    i_w_kgm2: float = 3.0
    r_eff_m: float = 0.33
    l_s_m: float = 0.7
    l_f_m: float = 0.8
    l_r_m: float = 0.8
    h_cg_m: float = 0.5
    k0: float = 30.0
    aero_drag_coeff: float = 0.43
    roll_a: float = 0.0136
    roll_b: float = 5.18e-7
    u_min: float = 0.0
    u_max: float = 10.0
    motor_tau_s: float = 0.01
    g_mps2: float = 9.81
    lat_transfer_front_share: float = 0.5

    def __post_init__(self) -> None:
        validate_vehicle_params(self)

    @property
    def mass_kg(self) -> float:
        """Total mass: sprung + 4 corners (kg)."""
        return self.m_sprung_kg + 4.0 * self.m_unsprung_kg

    @property
    def wheelbase_m(self) -> float:
        """Wheelbase l_f + l_r (m)."""
        return self.l_f_m + self.l_r_m

    @property
    def torque_max_nm(self) -> float:
        """Motor torque limit at nominal gain: k0*u_max (Nm)."""
        return self.k0 * self.u_max

    @property
    def wheel_x_m(self) -> tuple:
        """Longitudinal wheel positions (fl, fr, rl, rr) relative to the CG (m)."""
        return (self.l_f_m, self.l_f_m, -self.l_r_m, -self.l_r_m)

    @property
    def wheel_y_m(self) -> tuple:
        """Lateral wheel positions (fl, fr, rl, rr) relative to the CG (m), left positive."""
        return (self.l_s_m, -self.l_s_m, self.l_s_m, -self.l_s_m)


_POSITIVE = ('m_sprung_kg', 'i_z_kgm2', 'i_w_kgm2', 'r_eff_m', 'l_s_m', 'l_f_m', 'l_r_m', 'k0',
             'g_mps2', 'h_cg_m')
_NON_NEGATIVE = ('m_unsprung_kg', 'aero_drag_coeff', 'roll_a', 'roll_b', 'motor_tau_s')


def validate_vehicle_params(p: VehicleParams) -> None:
    """Check a parameter set; raise ValueError naming the first bad field.

    :param p: parameters to check.
    :raises ValueError: on a non-finite, non-positive or inconsistent value.
    """
    for f in fields(p):
        value = getattr(p, f.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f'vehicle parameter {f.name} must be a number, got {value!r}')
        if not math.isfinite(value):
            raise ValueError(f'vehicle parameter {f.name} must be finite, got {value!r}')
    for name in _POSITIVE:
        if getattr(p, name) <= 0.0:
            raise ValueError(f'vehicle parameter {name} must be > 0, got {getattr(p, name)!r}')
    for name in _NON_NEGATIVE:
        if getattr(p, name) < 0.0:
            raise ValueError(f'vehicle parameter {name} must be >= 0, got {getattr(p, name)!r}')
    if p.u_max <= p.u_min:
        raise ValueError(f'u_max ({p.u_max}) must be > u_min ({p.u_min})')
    if not 0.0 <= p.lat_transfer_front_share <= 1.0:
        raise ValueError('lat_transfer_front_share must be in [0, 1], '
                         f'got {p.lat_transfer_front_share!r}')


def default_vehicle_yaml() -> str:
    """Path of the packaged vehicle.yaml."""
    return os.path.join(config_dir(_PACKAGE), 'vehicle.yaml')


def load_vehicle_params(path: str | None = None,
                        overrides: Dict[str, Any] | None = None) -> VehicleParams:
    """Load VehicleParams from a ROS parameter file (keys ``vehicle.<field>``) plus overrides.

    :param path: YAML path; None = packaged config/vehicle.yaml.
    :param overrides: field name -> value, applied after the file (e.g. {'k0': 25.0}).
    :returns: validated VehicleParams.
    :raises ValueError: unknown key or invalid value (with the reason).
    """
    path = path or default_vehicle_yaml()
    flat = read_param_file(path)
    names = {f.name for f in fields(VehicleParams)}
    values: Dict[str, Any] = {}
    for key, value in flat.items():
        if not key.startswith('vehicle.'):
            continue
        name = key[len('vehicle.'):]
        if name not in names:
            raise ValueError(f'unknown vehicle parameter {name!r} in {path}')
        values[name] = float(value) if isinstance(value, int) and not isinstance(value, bool) \
            else value
    for name, value in (overrides or {}).items():
        if name not in names:
            raise ValueError(f'unknown vehicle parameter override {name!r}; '
                             f'known: {sorted(names)}')
        values[name] = value
    return VehicleParams(**values)


def with_overrides(p: VehicleParams, **changes: Any) -> VehicleParams:
    """Return a copy of ``p`` with fields changed (validated).

    :param p: base parameters.
    :param changes: field=value pairs.
    """
    return replace(p, **changes)
