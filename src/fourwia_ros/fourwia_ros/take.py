"""Subscriptions that take every message the reader holds on each callback.

rclpy's EventsExecutor takes exactly as many messages per event as the middleware reported,
and Fast DDS was seen to report fewer than it delivered: the rest stay in the reader and every
later event takes the oldest first, so a subscription falls behind for good. Taking until a
take returns None keeps it current on either executor; the take that finds nothing costs one
rcl call. Every fourwia consumer subscribes this way: the nodes' inputs
(:meth:`fourwia_ros.base_node.FourwiaNode.create_decoded_subscription`), bringup's monitor and
lifecycle watch, the recorder.
"""

from __future__ import annotations

from typing import Any, Callable


def subscribe_take_all(node: Any, msg_type: Any, topic: str, callback: Callable[..., None],
                       qos: Any, raw: bool = False, with_info: bool = False) -> Any:
    """``node.create_subscription`` whose every callback also takes, and hands to ``callback``
    one by one, all further messages the subscription holds (until a take returns None).

    Why: see this module. At the end of a two-graph run under load the recorder's final
    wait-set drain had found up to 312 ``/tf`` and 12 ``/diagnostics`` messages left (3 of 5
    rounds) before its subscriptions took this way; the final drains stay for the last
    messages.

    :param raw: serialized bytes to ``callback`` (as create_subscription's ``raw``)
    :param with_info: ``callback(msg, info)`` with the middleware's message info (not on
        Jazzy's EventsExecutor, which cannot call such a callback), else ``callback(msg)``
    :return: the rclpy Subscription
    """
    holder: list[Any] = []

    def take_rest() -> None:
        sub = holder[0]
        while True:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return
            if with_info:
                callback(taken[0], taken[1])
            else:
                callback(taken[0])

    if with_info:
        def on_message(msg: Any, info: Any) -> None:   # rclpy passes info to two arguments
            callback(msg, info)
            take_rest()
    else:
        def on_message(msg: Any) -> None:
            callback(msg)
            take_rest()

    sub = node.create_subscription(msg_type, topic, on_message, qos, raw=raw)
    holder.append(sub)
    return sub
