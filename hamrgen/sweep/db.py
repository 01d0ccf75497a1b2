"""The sweep's results database: one SQLite file, one row per trial (docs/sweep.md, "Schema").

Only the sweep's driver process writes (the workers return their results to it), one
transaction per finished trial, so a kill at any moment leaves every committed trial and
nothing half-written (SQLite's journal). ``meta`` names the hamrgen version that made the
file; ``robots`` the robot and design hashes each robot's trials were run with: a database
of another version, robot description or design is refused (``force`` starts a new one).
"""

from __future__ import annotations

import json
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

from hamrgen._version import __version__
from hamrgen.sweep.grid import SweepError, Trial

SCHEMA_VERSION = 1

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS robots (
    name TEXT PRIMARY KEY, robot_sha256 TEXT NOT NULL, design_sha256 TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS trials (
    key TEXT PRIMARY KEY,
    robot TEXT NOT NULL, robot_sha256 TEXT NOT NULL, design_sha256 TEXT NOT NULL,
    gait TEXT NOT NULL, freq_Hz REAL NOT NULL, s1 REAL NOT NULL, s2 REAL, s3 REAL,
    seed INTEGER NOT NULL, seconds REAL, mode TEXT NOT NULL,
    origin TEXT NOT NULL,            -- grid, or the search that proposed it (optimise-speed, ...)
    status TEXT NOT NULL,            -- ok | failed | infeasible | lost (worker died)
    error TEXT,
    v_mm_s REAL, nu REAL, sigma REAL, epsilon REAL, cot REAL,
    e_est_max REAL, e_cont_max REAL, gated_ticks INTEGER, ticks INTEGER,
    bit_exact INTEGER, mismatched_ticks INTEGER,
    wall_s REAL, worker TEXT, hamrgen_version TEXT NOT NULL, finished_utc TEXT NOT NULL,
    metrics_json TEXT);
"""

#: the metric columns a finished trial fills, in order
METRICS = ("v_mm_s", "nu", "sigma", "epsilon", "cot", "e_est_max", "e_cont_max", "gated_ticks",
           "ticks", "bit_exact", "mismatched_ticks")
#: statuses a re-run does not repeat ('lost', a trial whose worker died every retry, is)
FINISHED = ("ok", "failed", "infeasible")


@dataclass(frozen=True)
class Outcome:
    """A trial's result as the worker returns it and the database stores it."""

    trial: Trial
    status: str
    error: str | None = None
    metrics: dict | None = None       # the METRICS columns
    document: dict | None = None      # RUN.json-like metrics (without the trajectory)
    wall_s: float = 0.0
    worker: str = ""


def _connect(path: Path, readonly: bool = False) -> sqlite3.Connection:
    if readonly:
        return sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30)
    con = sqlite3.connect(path, timeout=30)
    con.execute("PRAGMA journal_mode=WAL")      # readers (sweep-report) never block the writer
    con.execute("PRAGMA synchronous=FULL")      # a committed trial survives a crash
    return con


def check_compatible(path: Path, robots: dict[str, tuple[str, str | None]]) -> None:
    """SweepError unless the database at ``path`` (if any) was made by this hamrgen version
    with the same robot and design hashes for every robot both name (a design hash None:
    not checked yet); reads only."""
    if not path.exists():
        return
    fix = "pass --force to start a new database there, or choose another --db / --out"
    try:
        con = _connect(path, readonly=True)
        try:
            meta = dict(con.execute("SELECT key, value FROM meta").fetchall())
            known = {n: (r, d) for n, r, d in con.execute(
                "SELECT name, robot_sha256, design_sha256 FROM robots")}
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise SweepError(f"{path}: not a hamrgen sweep database ({exc}); {fix}") from None
    if meta.get("hamrgen_version") != __version__ or meta.get("schema") != str(SCHEMA_VERSION):
        raise SweepError(f"{path}: made by hamrgen {meta.get('hamrgen_version', '?')} (schema "
                         f"{meta.get('schema', '?')}), this is hamrgen {__version__} (schema "
                         f"{SCHEMA_VERSION}); {fix}")
    for name, (r_sha, d_sha) in robots.items():
        if name in known and known[name][0] != r_sha:
            raise SweepError(f"{path}: its robot '{name}' is another description (sha256 "
                             f"{known[name][0][:12]}, this one {r_sha[:12]}); {fix}")
        if name in known and d_sha is not None and known[name][1] != d_sha:
            raise SweepError(f"{path}: its robot '{name}' was run with another design (sha256 "
                             f"{known[name][1][:12]}, this one {d_sha[:12]}); {fix}")


class SweepDB:
    """The open database of one sweep (the driver's connection)."""

    def __init__(self, path: Path, robots: dict[str, tuple[str, str]], force: bool = False):
        self.path = Path(path)
        if force:
            for suffix in ("", "-wal", "-shm"):
                Path(str(self.path) + suffix).unlink(missing_ok=True)
        else:
            check_compatible(self.path, robots)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.con = _connect(self.path)
        self.robots = robots
        with self.con:
            self.con.executescript(SCHEMA)
            self.con.execute("INSERT OR IGNORE INTO meta VALUES ('hamrgen_version', ?)", (__version__,))
            self.con.execute("INSERT OR IGNORE INTO meta VALUES ('schema', ?)", (str(SCHEMA_VERSION),))
            self.con.execute("INSERT OR IGNORE INTO meta VALUES ('created_utc', ?)", (_now(),))
            self.con.executemany("INSERT OR IGNORE INTO robots VALUES (?, ?, ?)",
                                 [(n, r, d) for n, (r, d) in robots.items()])

    def finished(self) -> set[str]:
        q = f"SELECT key FROM trials WHERE status IN ({','.join('?' * len(FINISHED))})"
        return {k for (k,) in self.con.execute(q, FINISHED)}

    def record(self, out: Outcome) -> None:
        """Commit one trial (a 'lost' row is replaced by a later attempt's result)."""
        t = out.trial
        r_sha, d_sha = self.robots[t.robot]
        m = out.metrics or {}
        row = (t.key, t.robot, r_sha, d_sha, t.gait, t.freq_Hz, t.s1, t.s2, t.s3, t.seed,
               t.seconds, t.mode, t.origin, out.status, out.error, *(m.get(k) for k in METRICS),
               out.wall_s, out.worker, __version__, _now(),
               None if out.document is None else json.dumps(out.document, default=float))
        with self.con:
            self.con.execute("DELETE FROM trials WHERE key = ? AND status = 'lost'", (t.key,))
            self.con.execute(f"INSERT OR IGNORE INTO trials VALUES ({','.join('?' * len(row))})", row)

    def close(self) -> None:
        self.con.close()


def rows(path: Path) -> list[dict]:
    """Every trial row of the database at ``path`` as a dict (sweep-report's input)."""
    if not Path(path).is_file():
        raise SweepError(f"{path}: no such sweep database; run `hamrgen sweep` first or fix --db")
    try:
        con = _connect(Path(path), readonly=True)
        try:
            con.row_factory = sqlite3.Row
            return [dict(r) for r in con.execute("SELECT * FROM trials ORDER BY key")]
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise SweepError(f"{path}: not a hamrgen sweep database ({exc})") from None


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


__all__ = ["SweepDB", "Outcome", "check_compatible", "rows", "SCHEMA", "SCHEMA_VERSION",
           "METRICS", "FINISHED"]
