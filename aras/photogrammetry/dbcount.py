"""Row counts of COLMAP's database, read with Python's own sqlite3.

`aras.photogrammetry.sfm` reads them between its steps, and during a step runs this file as
a script in a child process (see there why not in its own process). It imports the
standard library only, so the child runs it by path wherever the parent runs.
"""

from __future__ import annotations

import os
import sqlite3
import sys
import time


def count(db_path: str | os.PathLike[str], sql: str, timeout_s: float = 0.2) -> int | None:
    """The query's count; None while the database is locked or not yet written."""
    try:
        con = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True, timeout=timeout_s)
        try:
            return int(con.execute(sql).fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return None


def poll(db_path: str, sql: str, period_s: float) -> None:
    """Print the count every period, until the parent ends this process or is gone."""
    parent = os.getppid()
    while os.getppid() == parent:
        n = count(db_path, sql)
        if n is not None:
            print(n, flush=True)
        time.sleep(period_s)


if __name__ == "__main__":
    poll(sys.argv[1], sys.argv[2], float(sys.argv[3]))
