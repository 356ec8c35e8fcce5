"""Run a campaign on Dask distributed: a LocalCluster of processes, or an existing scheduler.

The client expands the campaign, skips every key its store already holds (resume), groups the
rest into tasks (:func:`spec.group_runs`), submits them, and commits each finished task's rows
to the store as it completes (``as_completed``), so a kill loses only the tasks in flight.
A task whose worker died more than Dask's ``allowed-failures`` times, or that raised outside a
run, has its runs recorded as failed with the error. Progress (runs done, failed, rate, time
left) goes to stderr.

Default cluster: ``LocalCluster(n_workers=N, threads_per_worker=1, processes=True)``, N = the
cores (``os.cpu_count()``): the runs are pure-Python CPU work, so one single-threaded process per
core is what scales (threads would share one interpreter lock).
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from typing import Any, Callable, TextIO

from .spec import Campaign, group_runs
from .store import Store, now_text
from .traces import D0_GRID_N
from .worker import code_version, input_columns, run_group


class Progress:
    """A one-line progress bar on a stream: done / total, failed, rate, time left."""

    def __init__(self, total: int, stream: TextIO | None = None, every_s: float = 5.0) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.t0 = time.monotonic()
        self.stream = stream if stream is not None else sys.stderr
        self.tty = getattr(self.stream, 'isatty', lambda: False)()
        self.every_s = every_s
        self._last = -1e9

    def line(self) -> str:
        el = time.monotonic() - self.t0
        rate = self.done / el if el > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float('nan')
        width = 30
        fill = int(width * self.done / self.total) if self.total else width
        eta = f'{int(left // 60)}m{int(left % 60):02d}s' if left == left else '?'
        return (f'[campaign] [{"#" * fill}{"." * (width - fill)}] {self.done}/{self.total} '
                f'done, {self.failed} failed, {rate:.2f} runs/s, {eta} left')

    def update(self, done: int, failed: int, force: bool = False) -> None:
        self.done += done
        self.failed += failed
        now = time.monotonic()
        if self.tty:
            self.stream.write('\r' + self.line())
        elif force or now - self._last >= self.every_s or self.done == self.total:
            self.stream.write(self.line() + '\n')
            self._last = now
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write('\n')
            self.stream.flush()


PROFILE_OFF = 'DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED'
"""Environment switch of the workers' statistical profiler: it samples every thread's stack
every 10 ms and, on these pure-Python runs, took the interpreter lock from the task often
enough to cost a third of a worker's throughput (measured: 1 worker 0.71x a serial loop with it,
see the bench part campaign); the campaign's workers run without it."""


def make_client(workers: int | None = None, scheduler: str | None = None):
    """A dask.distributed Client: on ``scheduler`` (an address), else a new LocalCluster."""
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout='30s')
        except OSError as err:
            raise ValueError(f'cannot reach the Dask scheduler {scheduler}: {err}') from None
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            client.close()
            raise ValueError(f'no worker joined the Dask scheduler {scheduler} in 60 s '
                             '(start them with: dask worker ADDRESS --nthreads 1)') from None
        return client
    n = workers or os.cpu_count() or 1
    # one single-threaded process per core; no numeric-library threads under them either
    for var in ('OMP_NUM_THREADS', 'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):
        os.environ.setdefault(var, '1')
    os.environ.setdefault(PROFILE_OFF, 'False')
    dask.config.set({'distributed.worker.profile.enabled':
                     os.environ[PROFILE_OFF].lower() not in ('false', '0', 'no')})
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=40)
    return Client(cluster)


def run_campaign(camp: Campaign, out_dir: str, *, workers: int | None = None,
                 scheduler: str | None = None, retry_failed: bool = False,
                 limit: int | None = None, progress: bool = True, client: Any = None,
                 on_result: Callable[[int], None] | None = None) -> dict:
    """Run (or resume) a campaign into out_dir; returns counts and timing.

    :param camp: the campaign (spec.load_campaign)
    :param out_dir: the campaign directory (store campaign.sqlite, campaign.yaml)
    :param workers: LocalCluster size (default: the cores)
    :param scheduler: address of an existing Dask scheduler (then workers is ignored)
    :param retry_failed: also redo the runs stored as failed
    :param limit: run at most this many of the remaining runs (for tests and trials)
    :param client: an existing dask Client to use (the caller closes it)
    :raises ValueError: out_dir holds another campaign
    """
    store = Store(out_dir)
    meta = store.meta()
    if meta.get('campaign') not in (None, camp.name):
        raise ValueError(f'{out_dir} holds campaign {meta["campaign"]!r}, not {camp.name!r}')
    version = code_version()
    if not meta:
        store.set_meta(campaign=camp.name, campaign_file=camp.path, campaign_yaml=camp.text,
                       created=now_text(), code_version=version,
                       d0_grid_max_n=max(D0_GRID_N))
        with open(os.path.join(out_dir, 'campaign.yaml'), 'w', encoding='utf-8') as fh:
            fh.write(camp.text)
    stored = store.finished()
    todo = [r for r in camp.runs
            if r['key'] not in stored or (retry_failed and stored[r['key']] != 'ok')]
    if limit is not None:
        todo = todo[:limit]
    skipped = len(camp.runs) - len(todo)
    result = {'campaign': camp.name, 'runs': len(camp.runs), 'already_stored': skipped,
              'submitted': len(todo), 'ok': 0, 'failed': 0, 'code_version': version}
    if not todo:
        store.close()
        result['wall_s'] = 0.0
        return result
    groups = group_runs(todo)
    bar = Progress(len(todo)) if progress else None
    t0 = time.monotonic()
    own = client is None
    if own:
        client = make_client(workers, scheduler)
    try:
        from dask.distributed import as_completed

        result['workers'] = len(client.scheduler_info(n_workers=-1)['workers'])
        futures = {client.submit(run_group, g, camp.name, pure=False): g
                   for g in groups}
        for fut in as_completed(futures):
            group = futures.pop(fut)
            try:
                results = fut.result()
            except Exception as err:  # noqa: BLE001 - the task died: its runs are failed
                text = f'task failed: {type(err).__name__}: {err}\n' + traceback.format_exc(
                    limit=3)
                results = []
                for run in group:
                    row = input_columns(run, camp.name, version)
                    row.update(status='failed', error=text[-4000:], finished_at=time.time())
                    results.append({'row': row})
            store.add(results)
            bad = sum(r['row']['status'] != 'ok' for r in results)
            result['ok'] += len(results) - bad
            result['failed'] += bad
            if bar:
                bar.update(len(results), bad)
            if on_result:
                on_result(len(results))
    finally:
        if bar:
            bar.close()
        if own:
            cluster = getattr(client, 'cluster', None)
            client.close()
            if cluster is not None:
                cluster.close()
        store.close()
    result['wall_s'] = time.monotonic() - t0
    return result
