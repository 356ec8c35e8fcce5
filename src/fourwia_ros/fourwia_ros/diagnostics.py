"""/diagnostics helpers: diagnostic_msgs statuses with key-values formatted as text."""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue


def diagnostic_status(name: str, level: int, message: str, hardware_id: str = '',
                      values: dict[str, Any] | None = None) -> DiagnosticStatus:
    """A DiagnosticStatus with key-values formatted as text (floats with 6 significant digits).

    :param level: DiagnosticStatus.OK / WARN / ERROR / STALE (an int or the message's bytes).
    """
    status = DiagnosticStatus(level=bytes([level]) if isinstance(level, int) else level,
                              name=name, message=message, hardware_id=hardware_id)
    for key, value in (values or {}).items():
        if isinstance(value, float):
            text = f'{value:.6g}'
        else:
            text = str(value)
        status.values.append(KeyValue(key=key, value=text))
    return status


def diagnostic_array(stamp: Any, statuses: list[DiagnosticStatus],
                     namespace: str = '/') -> DiagnosticArray:
    """A DiagnosticArray stamped ``stamp`` (builtin_interfaces/Time) holding ``statuses``.

    :param namespace: the publishing node's namespace. ``/diagnostics`` is one absolute topic
        for every graph in the domain, so under a namespace each status name gets it in front
        (``car1/fourwia/plant``) and two vehicles' statuses stay apart; at the root the names
        are as given.
    """
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    prefix = namespace.strip('/')
    if prefix:
        for status in statuses:
            status.name = f'{prefix}/{status.name}'
    msg.status = statuses
    return msg


def refused_values(input_errors: dict[str, int]) -> dict[str, int]:
    """The node's refused-input counts as /diagnostics key-values: ``refused_<kind>`` per kind
    (kinds sorted; see fourwia_ros.gate for what each kind means)."""
    return {f'refused_{k}': v for k, v in sorted(input_errors.items())}


def timing_values(values: dict[str, Any]) -> dict[str, Any]:
    """A node's deadline figures (its :class:`fourwia_ros.timing.PeriodWatch` values: worst
    period, stalls, missed deadlines, late commands, worst input age) with this process's
    garbage-collector pauses (:func:`fourwia_ros.timing.gc_watch`), as /diagnostics
    key-values."""
    from fourwia_ros.timing import gc_watch

    return {**values, **gc_watch().values()}
