"""The study's run store: ``DIR/results.sqlite`` (stdlib sqlite3), one row per run.

Rows are keyed by the run's configuration hash and written the moment a run finishes, by
the process that collects the results (workers never write), so an interrupted study
keeps every finished run and a restart skips them.

One study at a time writes to a folder: :func:`folder_lock` holds an exclusive lock on
``DIR/.lock`` for as long as a study runs (the operating system drops it when the process
ends, even by SIGKILL), and a second study on the same folder is a clear error.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import time
from pathlib import Path

from wmr_ocp.errors import FaultError, WmrOcpError
from wmr_ocp.jsonout import dumps_json
from wmr_ocp.outdir import folder_lock

__all__ = ["RunStore", "folder_lock"]

_JSON_KINDS = {
    list: "array",
    str: "string",
    int: "number",
    float: "number",
    bool: "boolean",
    type(None): "null",
}


def _code(exc: sqlite3.Error) -> int | None:
    """The primary result code of ``exc`` (extended codes keep it in their low byte)."""
    code = getattr(exc, "sqlite_errorcode", None)
    return None if code is None else code & 0xFF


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

    Attributes
    ----------
    unusable : dict of str to str
        Stored rows that are not finished runs (by configuration hash) and what they are
        instead, as :meth:`finished` last found them.

    Raises
    ------
    WmrOcpError
        If the file is not a study store, or cannot be written (said before any run).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.unusable: dict[str, str] = {}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._db = sqlite3.connect(self.path)
            self._db.execute(_SCHEMA)
            self._db.commit()
            self._db.execute("SELECT config_hash, row FROM runs LIMIT 1").fetchall()
            # A write that changes nothing: a store that cannot be written is said now,
            # not after the first run has been computed and cannot be kept.
            self._db.execute("DELETE FROM runs WHERE 0")
            self._db.commit()
        except sqlite3.DatabaseError as exc:
            if _code(exc) == sqlite3.SQLITE_READONLY or "readonly" in str(exc):
                raise WmrOcpError(
                    f"{self.path} is read-only ({exc}); a study stores every run there as "
                    "it finishes: make it writable or give another --out"
                ) from None
            if _code(exc) in (sqlite3.SQLITE_IOERR, sqlite3.SQLITE_FULL):
                raise FaultError(
                    f"cannot write the study store {self.path} ({exc}; a full disk or a "
                    "file-size limit?); no run was started"
                ) from None
            raise WmrOcpError(
                f"{self.path} is not a readable study store ({exc}); move it away to start "
                "the study afresh, or give another --out"
            ) from None

    def finished(self) -> dict[str, dict]:
        """All stored rows, by configuration hash.

        A row that is not a JSON object (``[]``, a number, text that is not JSON) is not
        a finished run: it is left out, so that it is run again, and listed in
        :attr:`unusable`.
        """
        try:
            stored = self._db.execute("SELECT config_hash, row FROM runs").fetchall()
        except sqlite3.DatabaseError as exc:
            raise WmrOcpError(
                f"{self.path} is damaged ({exc}); move it away to start the study afresh"
            ) from None
        rows: dict[str, dict] = {}
        self.unusable = {}
        for h, text in stored:
            try:
                row = json.loads(text)
            except (TypeError, ValueError):
                self.unusable[h] = "not JSON"
                continue
            if isinstance(row, dict):
                rows[h] = row
            else:
                self.unusable[h] = f"a JSON {_JSON_KINDS.get(type(row), 'value')}"
        return rows

    def put(self, row: dict) -> None:
        """Store (or replace) one finished run, committed at once.

        Raises
        ------
        FaultError
            If the store cannot be written (a full disk, a file-size limit, a store made
            read-only while the study runs): the runs stored before are kept.
        """
        try:
            self._db.execute(
                "INSERT OR REPLACE INTO runs (config_hash, study, finished_at, row) "
                "VALUES (?, ?, ?, ?)",
                (row["config_hash"], row["study"], time.time(), dumps_json(row, indent=None)),
            )
            self._db.commit()
        except sqlite3.DatabaseError as exc:
            with contextlib.suppress(sqlite3.Error):
                self._db.rollback()
            raise FaultError(
                f"cannot store a finished run in {self.path} ({exc}); the runs stored "
                "before it are kept there, and the study resumes from them when started "
                "again"
            ) from None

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
