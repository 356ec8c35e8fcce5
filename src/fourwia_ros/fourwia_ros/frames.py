"""Frames of the vehicle on the graph (REP-105): ``/tf``, ``/tf_static`` and ``robot_description``.

The odometry source (plant_node, or can_bridge_node on a car) broadcasts, beside each ``odom``
message and with its stamp, the transform ``odom -> base_link`` on ``/tf``, and with it (unless
``tf_joints`` is false) the moving joints of the description at the same sample's steering and
wheel rotation angles (``wheel_<w>_hub -> wheel_<w>_knuckle`` for the front steering,
``-> wheel_<w>_link`` for the spin), as robot_state_publisher would from ``wheel_states``
(run one instead with ``tf_joints:=false``); once, latched, the wheel-centre frames
``base_link -> wheel_<w>_hub`` on ``/tf_static`` and the URDF of the vehicle it runs with on
``robot_description`` (std_msgs/String).

QoS as tf2 uses them: ``/tf`` reliable, volatile, depth 100; ``/tf_static`` and
``robot_description`` reliable, transient local, depth 1 (fourwia_ros.qos).

Node parameters (declared by :class:`FrameBroadcaster`): ``frame_prefix`` (put before every
frame name, as robot_state_publisher's frame_prefix; by default the node's namespace, so that
two vehicles under ``/car1`` and ``/car2`` broadcast ``car1/odom -> car1/base_link`` and
``car2/odom -> car2/base_link`` on the one ``/tf``),
``odom_frame``, ``base_frame``, ``tf_every`` (broadcast /tf every N-th sample; 0 = never) and
``tf_joints``.

The TFMessage bytes are built here (:func:`encode_tf_message`, plain CDR as rmw_fastrtps
writes it; the tests compare with rclpy.serialization) because fourwia_ros.cdr does not encode
sequences of messages; one broadcast costs a single struct pack.
"""

from __future__ import annotations

import math
import struct
from typing import Any, NamedTuple, Sequence

from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from fourwia_model.params import VehicleParams
from fourwia_model.urdf import moving_joints, vehicle_urdf, wheel_mounts
from fourwia_ros.params import ParameterError
from fourwia_ros.qos import LATCHED_QOS, TF_QOS, TF_STATIC_QOS

_HEADER_LE = b'\x00\x01\x00\x00'


class Transform(NamedTuple):
    """One TransformStamped: stamp, parent and child frame, translation (m), rotation (x, y,
    z, w)."""

    stamp_ns: int
    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def _string(text: str, offset: int) -> tuple[bytes, int]:
    """CDR string at ``offset`` (from the data start): padding to 4, uint32 length with the
    NUL, the bytes."""
    raw = text.encode('utf-8') + b'\x00'
    pad = (-offset) % 4
    out = b'\x00' * pad + struct.pack('<I', len(raw)) + raw
    return out, offset + len(out)


def _frames_block(parent: str, child: str, offset: int) -> tuple[bytes, int]:
    """The two frame-id strings and the padding to the 8-aligned translation."""
    a, offset = _string(parent, offset)
    b, offset = _string(child, offset)
    pad = (-offset) % 8
    return a + b + b'\x00' * pad, offset + pad


def _split_ns(t_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return sec, nsec


def encode_tf_message(transforms: Sequence[Transform]) -> bytes:
    """Serialize a tf2_msgs/TFMessage (little-endian plain CDR, with the encapsulation header).

    :raises ValueError: a non-finite translation or rotation, or a stamp outside int32 seconds.
    """
    parts = [struct.pack('<I', len(transforms))]
    offset = 4
    for tf in transforms:
        values = tuple(tf.translation) + tuple(tf.rotation)
        if len(values) != 7 or not all(math.isfinite(v) for v in values):
            raise ValueError(f'transform {tf.parent} -> {tf.child}: non-finite or wrong-length '
                             f'translation/rotation {values}')
        sec, nsec = _split_ns(tf.stamp_ns)
        if not -2**31 <= sec < 2**31:
            raise ValueError(f'stamp {tf.stamp_ns} ns outside int32 seconds')
        pad = (-offset) % 4
        parts.append(b'\x00' * pad + struct.pack('<iI', sec, nsec))
        offset += pad + 8
        block, offset = _frames_block(tf.parent, tf.child, offset)
        parts.append(block)
        parts.append(struct.pack('<7d', *values))
        offset += 56
    return _HEADER_LE + b''.join(parts)


class TfEncoder:
    """The bytes of a TFMessage with a fixed list of (parent, child) frames, fast.

    The layout of the frame names is fixed once; :meth:`encode` packs one stamp and a
    translation and rotation per transform.
    """

    def __init__(self, pairs: Sequence[tuple[str, str]]) -> None:
        fmt, blocks, offset = '<4sI', [], 4
        for parent, child in pairs:
            block, offset = _frames_block(parent, child, offset + 8)
            fmt += f'iI{len(block)}s7d'
            blocks.append(block)
            offset += 56
        self._struct = struct.Struct(fmt)
        self._blocks = blocks

    def encode(self, t_ns: int, poses: Sequence[Sequence[float]]) -> bytes:
        """TFMessage bytes: every transform stamped ``t_ns``; ``poses[i]`` = (x, y, z, qx, qy,
        qz, qw) of transform i.

        :raises ValueError: a non-finite value (nothing is published for it).
        """
        sec, nsec = _split_ns(t_ns)
        if len(poses) != len(self._blocks):
            raise ValueError(f'{len(poses)} poses for {len(self._blocks)} transforms')
        values: list = [_HEADER_LE, len(self._blocks)]
        for block, pose in zip(self._blocks, poses):
            # a sum is finite only if every term is (a nan or an inf stays in it)
            if not math.isfinite(sum(pose)) and not all(math.isfinite(v) for v in pose):
                raise ValueError(f'non-finite transform {tuple(pose)}')
            values += (sec, nsec, block, *pose)
        try:
            return self._struct.pack(*values)
        except struct.error as err:       # a pose of the wrong length
            raise ValueError(f'cannot encode the transforms: {err}') from None


def wheel_transforms(p: VehicleParams, base_frame: str, prefix: str = '',
                     stamp_ns: int = 0) -> list[Transform]:
    """The static transforms ``base_frame -> <prefix>wheel_<w>_hub`` of the wheel centres."""
    return [Transform(stamp_ns, base_frame, prefix + m.frame, (m.x_m, m.y_m, m.z_m),
                      (0.0, 0.0, 0.0, 1.0)) for m in wheel_mounts(p)]


def namespace_prefix(namespace: str) -> str:
    """The frame prefix of a node namespace: '/car1' -> 'car1/', '/' -> ''."""
    ns = namespace.strip('/')
    return ns + '/' if ns else ''


def _frame_rule(name: str) -> str | None:
    """A tf2 frame id: not empty, no leading '/' (tf2 refuses it), no blanks."""
    if not name or name.startswith('/') or any(c.isspace() for c in name):
        return f'{name!r} is not a frame name (empty, leading / or blanks)'
    return None


def _prefix_rule(prefix: str) -> str | None:
    return None if prefix == '' else _frame_rule(prefix)


class FrameBroadcaster:
    """A node's /tf, /tf_static and robot_description (see the module doc).

    :param node: a fourwia_ros.base_node.FourwiaNode (its ``param``, ``create_publisher`` and
        counted ``publish`` are used)
    :param vehicle: the parameters the node runs with (wheel positions, the URDF)
    """

    def __init__(self, node: Any, vehicle: VehicleParams) -> None:
        p = node.param
        self.prefix = p('frame_prefix', namespace_prefix(node.get_namespace()),
                        "put before every frame name; default: the node's namespace ('car1/' "
                        "under /car1, '' at the root)", check=_prefix_rule, read_only=True)
        self.odom_frame = self.prefix + p('odom_frame', 'odom', 'odometry frame (REP-105)',
                                          check=_frame_rule, read_only=True)
        self.base_frame = self.prefix + p('base_frame', 'base_link', 'body frame (REP-105)',
                                          check=_frame_rule, read_only=True)
        self.every = p('tf_every', 1, 'broadcast odom -> base_link on /tf every N-th sample; '
                       '0: never', lo=0, hi=100000, read_only=True)
        self.joints = p('tf_joints', True, 'with odom -> base_link, broadcast the moving joints '
                        '(steering, wheel spin) as robot_state_publisher would', read_only=True)
        if self.odom_frame == self.base_frame:
            raise ParameterError(f'odom_frame and base_frame are both {self.odom_frame!r}')
        self.node = node
        self.vehicle = vehicle
        self.pub_tf = node.create_publisher(TFMessage, '/tf', TF_QOS)
        self.pub_static = node.create_publisher(TFMessage, '/tf_static', TF_STATIC_QOS)
        self.pub_description = node.create_publisher(String, 'robot_description', LATCHED_QOS)
        pairs = [(self.odom_frame, self.base_frame)]
        self._joints = moving_joints()
        self._axes = tuple(axis for *_, axis in self._joints)
        if self.joints:
            pairs += [(self.prefix + parent, self.prefix + child)
                      for _, parent, child, _ in self._joints]
        self._tf = TfEncoder(pairs)
        self._tf_odom = TfEncoder(pairs[:1])
        self._count = 0
        self.refused = 0
        self.joints_refused = 0

    def publish_static(self, stamp_ns: int = 0) -> None:
        """Latch the wheel-centre frames and the URDF (once; again after a change)."""
        self.node.publish(self.pub_static, encode_tf_message(
            wheel_transforms(self.vehicle, self.base_frame, self.prefix, stamp_ns)))
        self.node.publish(self.pub_description, String(data=vehicle_urdf(self.vehicle)))

    def publish_odom(self, t_ns: int, x_m: float, y_m: float, yaw_rad: float,
                     wheel_angle_rad: Sequence[float] = (0.0,) * 4,
                     delta_rad: float = 0.0) -> None:
        """odom -> base_link at the odometry sample's stamp (every ``tf_every``-th call), with
        (``tf_joints``) the steering angle and the wheel rotation angles (fl, fr, rl, rr) of
        the same sample.

        A non-finite pose is not broadcast (counted in ``refused``): tf2 would refuse it too; a
        non-finite joint angle leaves the joints out of that broadcast (``joints_refused``).
        """
        if self.every <= 0:
            return
        self._count += 1
        if self._count < self.every:
            return
        self._count = 0
        half = 0.5 * yaw_rad
        poses = [(x_m, y_m, 0.0, 0.0, 0.0, math.sin(half), math.cos(half))]
        encoder = self._tf_odom
        if self.joints:
            steer = float(delta_rad)
            angles = [steer, steer, *(float(a) for a in wheel_angle_rad)]
            if math.isfinite(sum(angles)) or all(math.isfinite(a) for a in angles):
                encoder = self._tf
                for axis, a in zip(self._axes, angles):
                    s, c = math.sin(0.5 * a), math.cos(0.5 * a)
                    poses.append((0.0, 0.0, 0.0, 0.0, s, 0.0, c) if axis == 'y'
                                 else (0.0, 0.0, 0.0, 0.0, 0.0, s, c))
            else:
                self.joints_refused += 1     # stale steering or wheel reading: pose only
        try:
            data = encoder.encode(t_ns, poses)
        except ValueError:
            self.refused += 1
            return
        self.node.publish(self.pub_tf, data)
