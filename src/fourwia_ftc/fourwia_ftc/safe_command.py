"""The controller's safe command: for a sample it cannot control on (invalid, stale, refused by
the core), the last good command is held, then every torque ramps to zero
(fourwia_model.actuators.SafeRamp); zero torque when there was no good command yet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fourwia_model.actuators import SafeRamp, torque_to_u

from .controller import ControlOutput, FaultTolerantController


@dataclass
class SafeCommand:
    """Safe-command state of one controller.

    :ivar ramp: hold time and ramp rate
    :ivar k0: nominal motor gain, N m per unit u
    :ivar last_good: (time s, torque N m [4]) of the last good command, or None
    :ivar active: the last command sent was the safe one
    :ivar reason: why (the last safe command)
    :ivar entries: safe episodes so far
    :ivar cycles: safe commands sent so far
    """

    ramp: SafeRamp
    k0: float
    last_good: tuple[float, np.ndarray] | None = None
    active: bool = False
    reason: str = ''
    entries: int = 0
    cycles: int = 0

    def output(self, ctrl: FaultTolerantController, t_s: float, now_s: float,
               reason: str) -> tuple[ControlOutput, bool]:
        """The safe command for the sample stamped t_s.

        :param ctrl: the controller (its safe_output gives the status fields)
        :param t_s: sample time, s
        :param now_s: time the ramp is evaluated at (sample time in lockstep, clock in
            realtime), s
        :param reason: why (goes to ControlOutput.fallback)
        :return: (output, True when this starts a safe episode)
        """
        out = ctrl.safe_output(t_s, reason)
        if self.last_good is not None:
            t_good, torque = self.last_good
            torque = self.ramp.torque_after(torque, now_s - t_good)
            out.torque_cmd_nm = torque
            out.u = torque_to_u(torque, self.k0)
        entered = not self.active
        if entered:
            self.entries += 1
        self.active = True
        self.reason = reason
        self.cycles += 1
        return out, entered

    def sent(self, t_s: float, torque_nm: np.ndarray, safe: bool) -> None:
        """Record the command sent for t_s (a good one becomes the one to hold)."""
        if not safe:
            self.last_good = (t_s, torque_nm)

    def leave(self) -> bool:
        """A good cycle: the safe episode (if any) ends; True when one did."""
        was = self.active
        self.active = False
        return was
