"""The campaign store: one SQLite file, ``DIR/campaign.sqlite``.

Why SQLite: it is in Python's standard library (no new dependency for the store), one file a
user opens with any tool (``sqlite3 campaign.sqlite 'select ...'``, pandas, DB Browser) without
our code, and its transactions make resume simple and safe: each finished task's rows are
committed at once, so a campaign killed at any moment loses at most the tasks in flight, and a
resumed campaign skips every key already stored. Only the client process writes (the workers
return their rows), so there is one writer and no locking between machines. A Parquet dataset
would suit a much larger campaign read by a column engine; at thousands of runs a row store with
an index on the key is the simpler fit.

Tables:

* ``runs``: one row per run, the columns of :data:`worker.ROW_COLUMNS` (inputs, outcome,
  tracking, ``simulate_args``, code version, status and error text).
* ``healthy_blocks``: per run and debounce value, the fit statistics of each healthy block
  (see :mod:`.traces`).
* ``crossings``: per fault run, debounce value and d0 of the grid, the detection delay.
* ``meta``: key/value: campaign name, the campaign file's text, code version, created.
"""

from __future__ import annotations

import os
import sqlite3
import time
from typing import Any, Iterable

from .worker import ROW_COLUMNS

STORE_NAME = 'campaign.sqlite'
_TEXT = {'key', 'campaign', 'block', 'scenario', 'controller', 'fault', 'fault_wheel',
         'tire_mismatch', 'simulate_args', 'code_version', 'status', 'error', 'detected_wheel',
         'isolation', 'worker'}
_INT = {'seed', 'false_alarms', 'fallbacks'}


def _col_type(name: str) -> str:
    if name in _TEXT:
        return 'TEXT'
    if name in _INT:
        return 'INTEGER'
    return 'REAL'


class Store:
    """The SQLite store of one campaign directory."""

    def __init__(self, out_dir: str) -> None:
        os.makedirs(out_dir, exist_ok=True)
        self.path = os.path.join(out_dir, STORE_NAME)
        self.db = sqlite3.connect(self.path)
        cols = ', '.join(f'"{c}" {_col_type(c)}' + (' PRIMARY KEY' if c == 'key' else '')
                         for c in ROW_COLUMNS)
        with self.db:
            self.db.execute(f'CREATE TABLE IF NOT EXISTS runs ({cols})')
            self.db.execute('CREATE TABLE IF NOT EXISTS healthy_blocks (key TEXT, '
                            'debounce_s REAL, block_start_s REAL, block_len_s REAL, '
                            'peak_n REAL, PRIMARY KEY (key, debounce_s, block_start_s))')
            self.db.execute('CREATE TABLE IF NOT EXISTS crossings (key TEXT, debounce_s REAL, '
                            'd0_n REAL, delay_s REAL, other_s REAL, '
                            'PRIMARY KEY (key, debounce_s, d0_n))')
            self.db.execute('CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, '
                            'value TEXT)')

    def close(self) -> None:
        self.db.close()

    def meta(self) -> dict[str, str]:
        return dict(self.db.execute('SELECT name, value FROM meta'))

    def set_meta(self, **values: Any) -> None:
        with self.db:
            self.db.executemany('INSERT OR REPLACE INTO meta VALUES (?, ?)',
                                [(k, str(v)) for k, v in values.items()])

    def finished(self) -> dict[str, str]:
        """key -> status of every stored run."""
        return dict(self.db.execute('SELECT key, status FROM runs'))

    def add(self, results: Iterable[dict]) -> int:
        """Store the results of worker.run_one (one transaction); returns rows written."""
        n = 0
        names = ', '.join(f'"{c}"' for c in ROW_COLUMNS)
        marks = ', '.join('?' for _ in ROW_COLUMNS)
        with self.db:
            for res in results:
                row = res['row']
                key = row['key']
                self.db.execute('DELETE FROM healthy_blocks WHERE key = ?', (key,))
                self.db.execute('DELETE FROM crossings WHERE key = ?', (key,))
                self.db.execute(f'INSERT OR REPLACE INTO runs ({names}) VALUES ({marks})',
                                [row.get(c) for c in ROW_COLUMNS])
                self.db.executemany('INSERT INTO healthy_blocks VALUES (?, ?, ?, ?, ?)',
                                    [(key, *b) for b in res.get('blocks', ())])
                self.db.executemany('INSERT INTO crossings VALUES (?, ?, ?, ?, ?)',
                                    [(key, *c) for c in res.get('crossings', ())])
                n += 1
        return n

    def rows(self, where: str = '', params: tuple = ()) -> list[dict]:
        """Rows of ``runs`` as dicts (optionally filtered by an SQL WHERE clause)."""
        cur = self.db.execute(f'SELECT * FROM runs {("WHERE " + where) if where else ""}',
                              params)
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r)) for r in cur]


def now_text() -> str:
    return time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())
