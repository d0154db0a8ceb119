"""The study's run store: ``DIR/results.sqlite`` (stdlib sqlite3), one row per run.

Rows are keyed by the run's configuration hash and written the moment a run finishes, by
the process that collects the results (workers never write), so an interrupted study
keeps every finished run and a restart skips them.

One study at a time writes to a folder: :func:`folder_lock` holds an exclusive lock on
``DIR/.lock`` for as long as a study runs (the operating system drops it when the process
ends, even by SIGKILL), and a second study on the same folder is a clear error.
"""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path

from wmr_ocp.errors import WmrOcpError
from wmr_ocp.jsonout import dumps_json
from wmr_ocp.outdir import folder_lock

__all__ = ["RunStore", "folder_lock"]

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
        try:
            self._db = sqlite3.connect(self.path)
            self._db.execute(_SCHEMA)
            self._db.commit()
            self._db.execute("SELECT config_hash, row FROM runs LIMIT 1").fetchall()
        except sqlite3.DatabaseError as exc:
            raise WmrOcpError(
                f"{self.path} is not a readable study store ({exc}); move it away to start "
                "the study afresh, or give another --out"
            ) from None

    def finished(self) -> dict[str, dict]:
        """All stored rows, by configuration hash."""
        try:
            cur = self._db.execute("SELECT config_hash, row FROM runs")
            return {h: json.loads(r) for h, r in cur.fetchall()}
        except (sqlite3.DatabaseError, json.JSONDecodeError) as exc:
            raise WmrOcpError(
                f"{self.path} is damaged ({exc}); move it away to start the study afresh"
            ) from None

    def put(self, row: dict) -> None:
        """Store (or replace) one finished run, committed at once."""
        self._db.execute(
            "INSERT OR REPLACE INTO runs (config_hash, study, finished_at, row) "
            "VALUES (?, ?, ?, ?)",
            (row["config_hash"], row["study"], time.time(), dumps_json(row, indent=None)),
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
