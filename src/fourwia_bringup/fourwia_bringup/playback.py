"""What a replay is asked to do and what it did: the player's settings and result (no rclpy).

:class:`PlayOptions` (timing, topics, waits) and :class:`Lockstep` (waiting for the node under
test after each trigger) configure :class:`fourwia_bringup.replay.Player`; :class:`PlayResult`
is what its ``play()`` returns.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import dataclasses
from typing import Any

from fourwia_bringup.bag import BagMessage


class LockstepTimeoutError(RuntimeError):
    """The node under test did not answer a lockstep trigger in time."""


@dataclasses.dataclass
class PlayOptions:
    """How to play a bag.

    :param rate: playback speed factor (> 0) in timed mode.
    :param topics: only these topics (None: all).
    :param start_offset_s: start this many seconds after the bag's first message.
    :param duration_s: play only this much bag time from the start (None: to the end), as
        ``ros2 bag play --playback-duration``.
    :param loops: times to play the bag; 0 plays until shutdown.
    :param clock_hz: publish /clock from bag time at this rate (0: no clock).
    :param clock_on_message: also publish /clock just before every message.
    :param remap: bag topic -> topic to publish on.
    :param wait_for_subscribers: wait for matched subscriptions before the first message.
    :param wait_topics: topics to wait for (None: every played topic).
    :param wait_timeout_s: how long to wait for subscriptions (then go on, with a warning).
    :param match_delay_s: once all are matched, spin this long before the first message.
        Discovery is asymmetric: a publisher can see a subscription before the subscription
        has seen the publisher, and a volatile reader drops what comes in that window.
    :param publisher_depth: keep_last depth of the publishers (None: rosbag2's 10).
    :param ack_timeout_s: at the end, wait this long for reliable readers to acknowledge.
    """

    rate: float = 1.0
    topics: Sequence[str] | None = None
    start_offset_s: float = 0.0
    duration_s: float | None = None
    loops: int = 1
    clock_hz: float = 0.0
    clock_on_message: bool = False
    remap: dict[str, str] = dataclasses.field(default_factory=dict)
    wait_for_subscribers: bool = True
    wait_topics: Sequence[str] | None = None
    wait_timeout_s: float = 10.0
    match_delay_s: float = 0.5
    publisher_depth: int | None = None
    ack_timeout_s: float = 5.0

    def validate(self) -> None:
        """Check the options.

        :raises ValueError: on a non-positive rate, negative offset, loops or clock rate.
        """
        if not self.rate > 0.0:
            raise ValueError(f'rate must be > 0, got {self.rate}')
        if self.start_offset_s < 0.0:
            raise ValueError(f'start offset must be >= 0, got {self.start_offset_s}')
        if self.duration_s is not None and not self.duration_s > 0.0:
            raise ValueError(f'playback duration must be > 0, got {self.duration_s}')
        if self.loops < 0:
            raise ValueError(f'loops must be >= 0, got {self.loops}')
        if self.match_delay_s < 0.0:
            raise ValueError(f'match delay must be >= 0, got {self.match_delay_s}')
        if self.clock_hz < 0.0:
            raise ValueError(f'clock rate must be >= 0, got {self.clock_hz}')
        if self.publisher_depth is not None and self.publisher_depth < 1:
            raise ValueError(f'publisher depth must be >= 1, got {self.publisher_depth}')


@dataclasses.dataclass
class Lockstep:
    """Wait after each trigger message until the node under test has answered.

    At least one of ``ack_topic`` and ``condition`` must be given.

    :param trigger_topics: bag topics whose messages are triggers (None: every message).
    :param ack_topic: topic the node answers on.
    :param ack_type: its type (None: taken from the bag or the graph).
    :param match: 'stamp' waits for an answer whose key equals the trigger's key (default
        keys: header stamps); 'any' waits for any new message on ack_topic.
    :param condition: called with the trigger message between spins; waiting ends when it
        returns True (nodes added to ``player.executor``, the executor play() spins, are
        spun meanwhile).
    :param trigger_key: key of a trigger (default: its header stamp in ns).
    :param ack_key: key of an answer, from its serialized bytes (default: header stamp).
    :param timeout_s: how long to wait per trigger.
    :param on_timeout: 'raise' (LockstepTimeoutError) or 'continue' (counted in the result).
    :param wait_for_acked: after each publish, wait for reliable readers to acknowledge it
        before going on (keeps the order across topics at the reader). Slow: Fast DDS
        readers acknowledge on the writer's heartbeat, by default every 3 s. Prefer nodes
        that pair inputs by header stamp.
    """

    trigger_topics: Sequence[str] | None = None
    ack_topic: str | None = None
    ack_type: str | None = None
    match: str = 'stamp'
    condition: Callable[[BagMessage], bool] | None = None
    trigger_key: Callable[[BagMessage], Any] | None = None
    ack_key: Callable[[bytes], Any] | None = None
    timeout_s: float = 5.0
    on_timeout: str = 'raise'
    wait_for_acked: bool = False

    def validate(self) -> None:
        """Check the settings.

        :raises ValueError: if nothing to wait for, or a bad match/on_timeout/timeout.
        """
        if self.ack_topic is None and self.condition is None:
            raise ValueError('lockstep needs an ack_topic or a condition')
        if self.match not in ('stamp', 'any'):
            raise ValueError(f"match must be 'stamp' or 'any', got {self.match!r}")
        if self.on_timeout not in ('raise', 'continue'):
            raise ValueError(f"on_timeout must be 'raise' or 'continue', got {self.on_timeout!r}")
        if not self.timeout_s > 0.0:
            raise ValueError(f'timeout must be > 0, got {self.timeout_s}')


@dataclasses.dataclass
class PlayResult:
    """What a play did.

    :param published: messages published per bag topic.
    :param wall_time_s: wall time from the first to the last message.
    :param loops: complete passes over the bag.
    :param lockstep_timeouts: triggers not answered in time (on_timeout='continue').
    :param unmatched_topics: topics that had no subscriber when playing started.
    """

    published: dict[str, int]
    wall_time_s: float
    loops: int
    lockstep_timeouts: int = 0
    unmatched_topics: list[str] = dataclasses.field(default_factory=list)

    @property
    def message_count(self) -> int:
        """Messages published in total."""
        return sum(self.published.values())
