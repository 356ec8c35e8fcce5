"""Declaring node parameters with a descriptor and a check, and refusing bad values.

Pure helpers of :meth:`fourwia_ros.base_node.FourwiaNode.param`: the descriptor a parameter is
declared with (unit and range visible to ``ros2 param describe``) and the rule its values must
pass, at start and on every change.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)

Rule = Callable[[Any], 'str | None']
"""A parameter check: the reason to refuse a value, or None to accept it."""


class ParameterError(ValueError):
    """A parameter value that the node refuses, with the reason (the node stops at start with a
    one-line ``[fatal] invalid parameter: <reason>``, exit code 2)."""


def check_by(parse: Callable[[Any], Any]) -> Callable[[Any], str | None]:
    """A parameter ``check`` from a parser that raises ValueError: the reason, None if fine."""
    def check(value: Any) -> str | None:
        try:
            parse(value)
        except ValueError as err:
            return str(err)
        return None
    return check


def make_descriptor(default: Any, description: str, *, lo: float | None = None,
                    hi: float | None = None, choices: Sequence[str] | None = None,
                    read_only: bool = False) -> ParameterDescriptor:
    """The descriptor of a parameter: description (with its unit), range, choices, read-only.

    A float parameter is dynamically typed (``-p rate_hz:=200`` is accepted as 200.0; rcl's
    floating-point range would refuse the integer), so its range is checked by the rule only.
    """
    desc = ParameterDescriptor(description=description, read_only=read_only)
    if isinstance(default, bool):
        pass
    elif isinstance(default, int) and (lo is not None or hi is not None):
        desc.integer_range = [IntegerRange(
            from_value=int(lo if lo is not None else -2**63),
            to_value=int(hi if hi is not None else 2**63 - 1), step=0)]
    if choices:
        desc.additional_constraints = 'one of: ' + ', '.join(choices)
    if isinstance(default, float):
        desc.dynamic_typing = True
    return desc


def make_rule(name: str, default: Any, *, lo: float | None = None, hi: float | None = None,
              choices: Sequence[str] | None = None, check: Rule | None = None) -> Rule:
    """The rule the values of parameter ``name`` must pass: a number where the default is a
    float, finite, within [lo, hi], one of ``choices``, then ``check``."""
    def rule(value: Any) -> str | None:
        if isinstance(default, float) and (isinstance(value, bool)
                                           or not isinstance(value, (int, float))):
            return f'{name} must be a number, got {value!r}'
        if isinstance(value, float) and not math.isfinite(value):
            return f'{name} must be finite, got {value}'
        if lo is not None and value < lo:
            return f'{name} = {value} is below {lo}'
        if hi is not None and value > hi:
            return f'{name} = {value} is above {hi}'
        if choices and value not in choices:
            return f'{name} = {value!r} is not one of {list(choices)}'
        return check(value) if check else None
    return rule


def start_value(name: str, default: Any, value: Any, rule: Rule) -> Any:
    """The declared start value, refused by ``rule`` or taken as float where the default is.

    :raises ParameterError: the value is refused, with the reason.
    """
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f'{name} must be a number, got {value!r}')
        value = float(value)
    reason = rule(value)
    if reason:
        raise ParameterError(reason)
    return value


def refuse_fixed(params: list, current: dict, keys: Any, validate: Callable[[dict], Any],
                 why: str) -> SetParametersResult:
    """Parameter callback body for configuration that is fixed while running.

    Changes of parameters not in ``keys`` pass; a change of one in ``keys`` is refused, with the
    validation error of the new configuration (``validate({**current, **changed})`` raising
    ValueError or TypeError) when it is invalid, else with ``why``.
    """
    changed = {q.name: q.value for q in params if q.name in keys}
    if not changed:
        return SetParametersResult(successful=True)
    try:
        validate({**current, **changed})
    except (ValueError, TypeError) as err:
        return SetParametersResult(successful=False, reason=str(err))
    return SetParametersResult(successful=False, reason=why)
