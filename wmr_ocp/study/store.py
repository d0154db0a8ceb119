"""The study's run store: ``DIR/results.sqlite`` (stdlib sqlite3), one row per run.

Rows are keyed by the run's configuration hash and written the moment a run finishes, by
the process that collects the results (workers never write), so an interrupted study
keeps every finished run and a restart skips them.
"""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    config_hash TEXT PRIMARY KEY,
    study TEXT NOT NULL,
    finished_at REAL NOT NULL,
    row TEXT NOT NULL
)
"""


class RunStore:
    """Finished runs of one output folder.

    Parameters
    ----------
    path
        The sqlite file (created with its table if missing).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(self.path)
        self._db.execute(_SCHEMA)
        self._db.commit()

    def finished(self) -> dict[str, dict]:
        """All stored rows, by configuration hash."""
        cur = self._db.execute("SELECT config_hash, row FROM runs")
        return {h: json.loads(r) for h, r in cur.fetchall()}

    def put(self, row: dict) -> None:
        """Store (or replace) one finished run, committed at once."""
        self._db.execute(
            "INSERT OR REPLACE INTO runs (config_hash, study, finished_at, row) "
            "VALUES (?, ?, ?, ?)",
            (row["config_hash"], row["study"], time.time(), json.dumps(row, default=_plain)),
        )
        self._db.commit()

    def delete(self, hashes) -> None:
        """Forget runs (to run them again)."""
        self._db.executemany("DELETE FROM runs WHERE config_hash = ?", [(h,) for h in hashes])
        self._db.commit()

    def close(self) -> None:
        self._db.close()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _plain(x):
    """numpy scalars and the like, for JSON."""
    try:
        return x.item()
    except AttributeError:
        return str(x)
