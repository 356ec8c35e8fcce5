"""Stamps on a sampler's own cycle: what a sample's stamp should say when it arrives late.

A vehicle (its ECU, or the simulated plant's tick) samples once per period; the sample reaches a
node, or is published, a variable delay later. The estimators integrate over the differences of
the stamps, so a stamp taken at arrival (or at a late tick) is a wrong dt in every sample it
jitters: measured in-process on the j-turn, a mean delay of 2 ms raises the diagnosis'
stiffness factor from 1.11 to 1.19 and the healthy wheels' k_hat by 4 %, 4 ms to 1.30 and 10 %.
:class:`SampleClock` stamps each sample one period per sampler cycle after the previous stamp,
kept within [arrival - ``max_lag_ns``, arrival]: the stamps follow the least delayed arrivals
and advance by whole periods as the sampler does; a sampler that fell behind is followed
within max_lag. Pure (no ROS): used by the CAN bridge (fourwia_can.receiver) and by
plant_node in realtime (``stamp_on_cycle``).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ['SampleClock']


@dataclass
class SampleClock:
    """Stamps on the sampler's cycle (see the module doc).

    :param period_ns: the sampler's period, ns.
    :param max_lag_ns: a stamp is at most this much before its arrival, ns (a sampler that
        fell behind its schedule is followed; a larger delay spike shifts one stamp).
    """

    period_ns: int
    max_lag_ns: int
    last_ns: int | None = None

    def stamp(self, receive_ns: int, cycles: int = 1) -> int:
        """The stamp of a sample that arrived at receive_ns (ns), ``cycles`` sampler cycles
        after the previous one: increasing, never after its arrival when that is after the
        previous stamp."""
        if self.last_ns is None:
            t = receive_ns
        else:
            t = min(receive_ns, max(self.last_ns + max(1, cycles) * self.period_ns,
                                    receive_ns - self.max_lag_ns))
            t = max(t, self.last_ns + 1)
        self.last_ns = t
        return t
