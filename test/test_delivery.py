"""Nothing lost under load on the events executor (issue 15).

Two complete graphs (/car1 recorded, /car2) run at once in one domain, lockstep, beside two
busy-loop processes (one per core of the CI machine), every process on the default events
executor: every message the nodes published reached bringup's monitor and the recorder, the
diagnosis answered every sample and the controller every sample, and the final wait-set drains
of monitor and recorder had nothing left to take (the events executor took it all by itself).

Before the fix (Fast DDS's 3 s HEARTBEAT period; fourwia_ros.dds) this case lost the tail of a
stream behind one sample lost in transport in 1 to 4 rounds of 4 here (README "Events executor
everywhere"); the unit test below checks that the counting sees such a loss.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fourwia_bringup.delivery import lost_anything, run_cars, shortfalls
from fourwia_bringup.graph import pick_domain_id

ROOT = Path(__file__).resolve().parents[1]
_BASE = int(os.environ.get('FOURWIA_TEST_DOMAIN_BASE', os.getpid())) + 171


@pytest.mark.graph
def test_two_graphs_beside_two_busy_loops_lose_nothing_on_the_events_executor(tmp_path):
    summaries = run_cars(ROOT, tmp_path, pick_domain_id(_BASE), busy=2, executor='events')
    n = 601                                    # 3 s at 200 Hz, stamps 0 .. 3.0 s
    for car, summary in summaries.items():
        short = shortfalls(summary)
        assert not lost_anything({car: short}), (car, short)
        published = summary['messages']
        got = summary['graph']['received_by_monitor']
        # the monitor's streams, all of them, every sample of the run
        assert set(got) == {f'/{car}/{t}' for t in (
            'truth/plant', 'fault_diagnosis', 'wheel_torque_cmd', 'controller/status',
            'driver/reference')}, sorted(got)
        assert all(got[t] == published[t] == n for t in got), (car, got, published)
        assert summary['graph']['taken_by_final_drain'] == 0
        det = summary['diagnosis']['detected']
        assert [d['wheel'] for d in det] == [{'car1': 'rr', 'car2': 'fl'}[car]], det
    recorded = summaries['car1']['graph']['recorded']
    own = {t: c for t, c in recorded.items() if t.startswith('/car1/')}
    for topic in ('clock', 'wheel_states', 'odom', 'imu', 'driver/reference', 'truth/plant',
                  'fault_diagnosis', 'wheel_torque_cmd', 'controller/status'):
        assert own[f'/car1/{topic}'] == n, (topic, own)
    assert summaries['car1']['graph']['recorder_taken_by_final_drain'] == 0


def test_shortfalls_sees_a_lost_tail_and_a_drained_message():
    """The counting of the test above, on a summary shaped like the CI run of issue 15 (the
    monitor and the recorder of car1 got 120 of 601 controller/status)."""
    topics = ('/car1/wheel_states', '/car1/fault_diagnosis', '/car1/wheel_torque_cmd',
              '/car1/controller/status', '/diagnostics', '/tf')
    summary = {'messages': {t: 601 for t in topics},
               'graph': {'namespace': '/car1',
                         'received_by_monitor': {'/car1/controller/status': 601,
                                                 '/car1/fault_diagnosis': 601},
                         'recorded': {**{t: 601 for t in topics}, '/tf': 1202},
                         'taken_by_final_drain': 0, 'recorder_taken_by_final_drain': 0}}
    clean = shortfalls(summary)
    assert not lost_anything({'car1': clean}), clean        # /tf of two cars is not a loss
    summary['graph']['received_by_monitor']['/car1/controller/status'] = 120
    summary['graph']['recorded']['/car1/controller/status'] = 120
    summary['graph']['taken_by_final_drain'] = 3
    summary['messages']['/car1/wheel_torque_cmd'] = 600       # the controller missed one
    short = shortfalls(summary)
    assert short['monitor'] == {'/car1/controller/status': (601, 120)}
    assert short['recorder'] == {'/car1/controller/status': (601, 120),
                                 '/car1/wheel_torque_cmd': (600, 601)}
    assert short['graph'] == {'/car1/wheel_torque_cmd': (601, 600)}
    assert short['drain'] == {'taken_by_final_drain': 3}
    assert lost_anything({'car1': short})
