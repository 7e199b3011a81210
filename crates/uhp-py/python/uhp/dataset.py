"""Daemon MCAP logs to a hive-partitioned Parquet dataset (docs/dataset.md).

``export(logs, dataset)`` (or ``uhp export LOGS DATASET``) turns a tree of
uhp-daemon MCAP logs into four tables under ``dataset``::

    estimates/robot=R/date=YYYY-MM-DD/session=S/PART.parquet   one row per cycle
    estimates_decimated/...                                     every 10th cycle
    diagnostics/...                                             one row a second
    sessions/robot=R/date=YYYY-MM-DD/session=S/session.parquet  one row per session

zstd-compressed, each row with ``schema_version``. Robot and session come
from the log's metadata record (``robot_id``, ``session_id``), the part from
the file name, the date from the session's first frame (UTC). Each file
appears atomically (written under ``.staging`` and renamed), so a query never
reads half a file. Re-running converts only new or changed logs
(``_export_state.json``); a log cut by a crash is exported up to its last
whole chunk and marked ``complete = false``; a log that cannot be exported is
named with the reason in the report (``_export_report.json``) and the others
go on.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import re
import sys
import time
import uuid
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from . import _uhp
from .records import FLAGS
from .sessions import METRIC_UNITS, faults_per_hour, session_metrics

#: Bumped whenever a table's columns change meaning or type.
SCHEMA_VERSION = 2
ESTIMATES, DECIMATED, DIAGNOSTICS, SESSIONS = "estimates", "estimates_decimated", "diagnostics", "sessions"
TABLES = (ESTIMATES, DECIMATED, DIAGNOSTICS, SESSIONS)
STATE_FILE = "_export_state.json"
REPORT_FILE = "_export_report.json"
STAGING = ".staging"
#: Rows per Parquet row group (and per Arrow conversion slice).
ROW_GROUP = 1 << 20
#: Counters of the diagnostics record that count faults (summed as ``faults``).
FAULT_COUNTERS = ("malformed_input", "error_frames", "lost_sync", "cycles_incomplete", "cycles_timeout",
                  "silent_events", "drive_faults", "time_backwards", "log_dropped", "publish_errors",
                  "stuck_sensor", "bus_off", "bus_error")
ERROR_CLASSES = ("tx_timeout", "lost_arbitration", "controller", "protocol", "transceiver", "no_ack",
                 "bus_off", "bus_error", "restarted")
_NAME = re.compile(r"^[A-Za-z0-9._-]{1,64}$")
_SESSION = re.compile(r"^[A-Za-z0-9._-]{1,128}$")


class LogRejected(Exception):
    """A log that cannot be exported; the message says why."""


def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("the dataset export needs pyarrow: pip install 'uhp-py[dataset]'") from e
    return pa, pq


# ---- reading one log ----------------------------------------------------------------------


@dataclass
class Identity:
    """Where a log's rows go: from its metadata record and file name."""

    robot: str
    session: str
    part: str
    patient_id: Optional[str]
    date: str


def identify_log(path: Path, log: Dict[str, Any]) -> Identity:
    """The log's identity, or LogRejected naming what is wrong with it."""
    topics = {t: s for t, s in log["channels"]}
    if not log["library"] and not topics:
        raise LogRejected(f"not a readable MCAP file: {log['problem'] or 'no header record'}")
    if topics.get("/uhp/estimate") != "uhp_msgs/msg/Estimate":
        lib = log["library"] or "unknown"
        raise LogRejected(f"a log of another program (library `{lib}`, topics {sorted(topics) or 'none'}): "
                          "no uhp_msgs/msg/Estimate channel on /uhp/estimate")
    records = [kv for name, kv in log["metadata"] if name == "uhp-daemon"]
    if not records:
        raise LogRejected("no uhp-daemon metadata record: robot and session are unknown")
    md = records[0]
    robot = md.get("robot_id", "")
    session = md.get("session_id", "")
    if not robot:
        raise LogRejected("the metadata record has no robot_id (a daemon before robot_id was configurable)")
    if not _NAME.match(robot):
        raise LogRejected(f"robot_id `{robot}` is not a partition name (letters, digits, . _ -)")
    if not _SESSION.match(session):
        raise LogRejected(f"session_id `{session}` missing or not a partition name")
    msgs = log["messages"]
    if len(msgs) == 0:
        why = log["problem"] or "the log holds no estimate"
        raise LogRejected(f"no estimate in an intact chunk: {why}")
    versions = np.unique(msgs["header"]["layout_version"])
    if versions.tolist() != [_uhp.LAYOUT_VERSION]:
        raise LogRejected(f"payload layout version {versions.tolist()}, this reader knows {_uhp.LAYOUT_VERSION}")
    t0 = int(msgs["header"]["t_first_frame_ns"][0])
    date = _dt.datetime.fromtimestamp(t0 / 1e9, tz=_dt.timezone.utc).strftime("%Y-%m-%d")
    return Identity(robot, session, path.stem, md.get("patient_id") or None, date)


def estimate_columns(messages: np.ndarray) -> Dict[str, np.ndarray]:
    """One column per scalar of the published message (sub-arrays split as
    ``name_0``, ``name_1``, ...; the reserved word left out), plus ``trusted``."""
    cols: Dict[str, np.ndarray] = {}
    for part in ("header", "estimate"):
        rec = messages[part]
        for name in rec.dtype.names:
            if name == "reserved":
                continue
            v = rec[name]
            if v.dtype.kind in "ui":
                v = v.astype(np.int64)
            if v.ndim == 1:
                cols[name] = np.ascontiguousarray(v)
            else:
                for i in range(v.shape[1]):
                    cols[f"{name}_{i}"] = np.ascontiguousarray(v[:, i])
    cols["trusted"] = (cols["flags"] & FLAGS["UNTRUSTED"]) == 0
    return cols


def diagnostics_columns(diag: Dict[str, Any]) -> Dict[str, np.ndarray]:
    cols: Dict[str, np.ndarray] = {}
    for name, v in diag.items():
        if name == "error_classes":
            a = np.asarray(v, dtype=np.int64).reshape(-1, len(ERROR_CLASSES))
            for i, c in enumerate(ERROR_CLASSES):
                cols[f"error_class_{c}"] = a[:, i]
        elif name == "progress":
            cols[name] = np.asarray(v, dtype=np.float64)
        elif name == "bus_silent":
            cols[name] = np.asarray(v, dtype=bool)
        else:
            cols[name] = np.asarray(v, dtype=np.int64)
    return cols


# ---- writing ------------------------------------------------------------------------------


def partition_dir(root: Path, table: str, ident_robot: str, date: str, session: str) -> Path:
    return root / table / f"robot={ident_robot}" / f"date={date}" / f"session={session}"


def constant_string(pa: Any, value: Optional[str], n: int) -> Any:
    """``n`` rows of one string (None: null) as a dictionary column. A null is
    a null index into an empty dictionary: Parquet writers cannot store a
    null inside the dictionary itself (pyarrow refuses it)."""
    if value is None:
        return pa.DictionaryArray.from_arrays(pa.nulls(n, pa.int32()), pa.array([], pa.string()))
    return pa.DictionaryArray.from_arrays(pa.array(np.zeros(n, np.int32)), pa.array([value], pa.string()))


def write_atomic(root: Path, final: Path, cols: Dict[str, Any], constants: Dict[str, Any],
                 units: Optional[Dict[str, Tuple[str, str]]] = None) -> int:
    """Write one Parquet file under .staging and rename it into place;
    ``units`` gives columns their ``unit`` and ``description`` field metadata."""
    pa, pq = _pa()
    n = len(next(iter(cols.values()))) if cols else 0
    arrays = {k: v if isinstance(v, pa.Array) else pa.array(v) for k, v in cols.items()}
    for k, v in constants.items():
        if isinstance(v, str) or v is None:
            arrays[k] = constant_string(pa, v, n)
        elif isinstance(v, bool):
            arrays[k] = pa.array(np.full(n, v, bool))
        else:
            arrays[k] = pa.array(np.full(n, v, np.int32))
    table = pa.table(arrays)
    if units:
        schema = pa.schema([f.with_metadata({"unit": units[f.name][0], "description": units[f.name][1]})
                            if f.name in units else f for f in table.schema])
        table = pa.Table.from_arrays(table.columns, schema=schema)
    staging = root / STAGING
    staging.mkdir(parents=True, exist_ok=True)
    tmp = staging / f"{uuid.uuid4().hex}.parquet"
    try:
        pq.write_table(table, tmp, compression="zstd", row_group_size=ROW_GROUP)
        final.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()
    return n


@dataclass
class PartResult:
    """What happened to one log file."""

    file: str
    status: str  # exported | unchanged | rejected
    message: str = ""
    robot: Optional[str] = None
    session: Optional[str] = None
    date: Optional[str] = None
    part: Optional[str] = None
    patient_id: Optional[str] = None
    rows: int = 0
    #: The writer finished the file (its data-end record was read); None when
    #: the file could not be read at all.
    complete: Optional[bool] = None
    bytes: int = 0
    size: int = 0
    mtime_ns: int = 0
    #: Read in this run (False: known from an earlier run, file unchanged).
    new: bool = True


def export_file(root: str, path: str, decimate: int) -> Dict[str, Any]:
    """Read, check and write one log (runs in a worker process)."""
    p = Path(path)
    st = p.stat()
    res = PartResult(file=path, status="rejected", size=st.st_size, mtime_ns=st.st_mtime_ns)
    written: List[Path] = []
    try:
        log = _uhp.read_log(path)
        res.bytes = int(log["bytes"])
        res.complete = bool(log["complete"])
        ident = identify_log(p, log)
        msgs = log["messages"]
        cut = not log["complete"]
        if cut:
            why = log["problem"] or "no data-end record"
            res.message = f"cut log (after a crash?): exported its intact chunks ({why})"
        elif log["problem"]:
            res.message = f"damaged chunks skipped, the intact rest exported ({log['problem']})"
        const = dict(schema_version=SCHEMA_VERSION, patient_id=ident.patient_id, part=ident.part, complete=not cut)
        r = Path(root)
        cols = estimate_columns(msgs)
        name = f"{ident.part}.parquet"
        out = {t: partition_dir(r, t, ident.robot, ident.date, ident.session) / name
               for t in (ESTIMATES, DECIMATED, DIAGNOSTICS)}
        written.append(out[ESTIMATES])
        res.rows = write_atomic(r, out[ESTIMATES], cols, const)
        if decimate > 1:
            keep = cols["sequence"] % decimate == 0
            dec = {k: v[keep] for k, v in cols.items()}
            written.append(out[DECIMATED])
            write_atomic(r, out[DECIMATED], dec, dict(const, decimation=decimate))
        written.append(out[DIAGNOSTICS])
        write_atomic(r, out[DIAGNOSTICS], diagnostics_columns(log["diagnostics"]), const)
        res.status = "exported"
        res.robot, res.session, res.date, res.part = ident.robot, ident.session, ident.date, ident.part
        res.patient_id = ident.patient_id
    except LogRejected as e:
        res.message = str(e)
    except Exception as e:  # noqa: BLE001 - one log's failure must not stop the others
        res.message = f"cannot export: {type(e).__name__}: {e}"
    if res.status != "exported":
        # No part of a log that failed midway stays where a query reads.
        for f in written:
            if f.exists():
                f.unlink()
        res.rows = 0
    return asdict(res)


# ---- sessions -----------------------------------------------------------------------------

_METRIC_COLUMNS = ["t", "flags", "q_0", "q_1", "tilt", "x_cn_0", "x_cn_1", "x_cn_2", "x_cn_dot_0", "x_cn_dot_1",
                   "x_cn_dot_2", "f_cn_0", "f_cn_1", "f_cn_2", "t_first_frame_ns"]


def write_session(root: str, robot: str, session: str, date: str, parts: List[Dict[str, Any]]) -> Dict[str, Any]:
    """Recompute one session's row from its exported parts (a worker process)."""
    try:
        return _write_session(root, robot, session, date, parts)
    except Exception as e:  # noqa: BLE001 - reported, the other sessions go on
        return {"robot": robot, "session": session, "date": date, "metrics": None,
                "warning": f"no session row: {type(e).__name__}: {e}"}


def _write_session(root: str, robot: str, session: str, date: str, parts: List[Dict[str, Any]]) -> Dict[str, Any]:
    pa, pq = _pa()
    r = Path(root)
    est_dir = partition_dir(r, ESTIMATES, robot, date, session)
    diag_dir = partition_dir(r, DIAGNOSTICS, robot, date, session)
    parts = sorted(parts, key=lambda p: p["part"])
    est = pa.concat_tables([pq.read_table(est_dir / f"{p['part']}.parquet", columns=_METRIC_COLUMNS)
                            for p in parts])
    c = {k: est.column(k).to_numpy() for k in _METRIC_COLUMNS}
    stack = lambda *names: np.column_stack([c[n] for n in names])  # noqa: E731
    m = session_metrics(c["t"], c["flags"], stack("q_0", "q_1"), c["tilt"], stack("x_cn_0", "x_cn_1", "x_cn_2"),
                        stack("x_cn_dot_0", "x_cn_dot_1", "x_cn_dot_2"), stack("f_cn_0", "f_cn_1", "f_cn_2"),
                        FLAGS["UNTRUSTED"])
    row: Dict[str, Any] = m.as_dict()
    row["start_ns"] = int(c["t_first_frame_ns"][0])
    row["end_ns"] = int(c["t_first_frame_ns"][-1])
    row["parts"] = len(parts)
    row["complete"] = all(p["complete"] for p in parts)
    row["patient_id"] = parts[0]["patient_id"]
    last: Dict[str, int] = {}
    last_t = -1
    for p in parts:
        d = pq.read_table(diag_dir / f"{p['part']}.parquet")
        if d.num_rows and d.column("t_ns")[-1].as_py() > last_t:
            last_t = d.column("t_ns")[-1].as_py()
            last = {k: d.column(k)[-1].as_py() for k in d.column_names
                    if k not in ("t_ns", "schema_version", "patient_id", "part", "complete", "progress",
                                 "bus_silent", "subscribers", "cycle_flags_seen", "estimate_flags_seen")
                    and not k.startswith("error_class_")}
    for k, v in last.items():
        row[f"diag_{k}"] = v
    row["faults"] = int(sum(last.get(k, 0) for k in FAULT_COUNTERS))
    row["faults_per_hour"] = faults_per_hour(row["faults"], m.duration_s)
    row["week"] = iso_week(date)
    # A metric no trusted cycle allows is null, not NaN.
    cols = {k: pa.array([v], type=_session_type(pa, k)) for k, v in row.items() if k != "patient_id"}
    units = dict(METRIC_UNITS, **SESSION_UNITS)
    units.update({k: ("1", f"the run's diagnostics counter {k[5:]} (cumulative) at its last record")
                  for k in row if k.startswith("diag_")})
    write_atomic(r, partition_dir(r, SESSIONS, robot, date, session) / "session.parquet", cols,
                 dict(schema_version=SCHEMA_VERSION, patient_id=row["patient_id"]), units)
    warning = "" if m.trusted_cycles else "no trusted estimate: the session's metrics are empty (null)"
    return {"robot": robot, "session": session, "date": date, "warning": warning, "metrics": row}


#: Unit and meaning of the sessions table's columns that are not metrics.
SESSION_UNITS: Dict[str, Tuple[str, str]] = {
    "start_ns": ("ns", "first frame of the session, UTC since 1970-01-01"),
    "end_ns": ("ns", "first frame of the session's last cycle, UTC since 1970-01-01"),
    "parts": ("1", "log files of the session"),
    "complete": ("", "every part was closed by its writer (false: cut by a crash)"),
    "faults": ("1", "sum of the fault counters of the run's last diagnostics record"),
    "faults_per_hour": ("1/h", "faults / (duration_s / 3600)"),
    "week": ("date", "Monday of the ISO week of the session's date"),
}


def iso_week(date: str) -> _dt.date:
    """The Monday of the ISO week of a ``YYYY-MM-DD`` date."""
    d = _dt.date.fromisoformat(date)
    return d - _dt.timedelta(days=d.weekday())


def _session_type(pa: Any, key: str) -> Any:
    if key == "week":
        return pa.date32()
    if key in ("cycles", "trusted_cycles", "start_ns", "end_ns", "parts", "faults", "movements") \
            or key.startswith("diag_"):
        return pa.int64()
    if key == "complete":
        return pa.bool_()
    return pa.float64()


# ---- the export ---------------------------------------------------------------------------


@dataclass
class ExportReport:
    """One run of the export: every log looked at, and the sessions rewritten."""

    files: List[PartResult] = field(default_factory=list)
    sessions: List[Dict[str, Any]] = field(default_factory=list)
    seconds: float = 0.0

    def of(self, status: str) -> List[PartResult]:
        return [f for f in self.files if f.status == status]

    @property
    def rejected(self) -> List[PartResult]:
        return self.of("rejected")

    @property
    def cut(self) -> List[PartResult]:
        return [f for f in self.files if f.status == "exported" and not f.complete]

    @property
    def rows(self) -> int:
        return sum(f.rows for f in self.of("exported"))

    @property
    def bytes_read(self) -> int:
        return sum(f.bytes for f in self.of("exported"))

    def lines(self) -> List[str]:
        out = []
        for f in self.files:
            if f.status == "rejected":
                out.append(f"rejected: {f.file}: {f.message}")
            elif f.status == "exported" and f.message:
                out.append(f"warning: {f.file}: {f.message}")
        for s in self.sessions:
            if s["warning"]:
                out.append(f"warning: session {s['robot']}/{s['session']}: {s['warning']}")
        ex = self.of("exported")
        out.append(f"{len(ex)} logs exported ({self.rows} estimates, {self.bytes_read / 1e6:.1f} MB of MCAP), "
                   f"{len(self.of('unchanged'))} unchanged, {len(self.rejected)} rejected, "
                   f"{len(self.sessions)} sessions written in {self.seconds:.2f} s")
        return out


def find_logs(root: Path) -> List[Path]:
    """Every ``*.mcap`` under ``root`` (or ``root`` itself), in path order."""
    if root.is_file():
        return [root]
    return sorted(p for p in root.rglob("*.mcap") if p.is_file())


def _load_state(dst: Path) -> Dict[str, Any]:
    f = dst / STATE_FILE
    if not f.exists():
        return {"schema_version": SCHEMA_VERSION, "files": {}}
    state = json.loads(f.read_text())
    if state.get("schema_version") != SCHEMA_VERSION:
        raise ValueError(f"{f}: dataset of schema version {state.get('schema_version')}, this export writes "
                         f"{SCHEMA_VERSION}: export into a new directory")
    return state


def _save_json(dst: Path, name: str, obj: Any) -> None:
    tmp = dst / f".{name}.tmp"
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True))
    os.replace(tmp, dst / name)


def _remove_outputs(dst: Path, old: Dict[str, Any]) -> None:
    for table in (ESTIMATES, DECIMATED, DIAGNOSTICS):
        f = partition_dir(dst, table, old["robot"], old["date"], old["session"]) / f"{old['part']}.parquet"
        if f.exists():
            f.unlink()


def export(logs: os.PathLike | str, dataset: os.PathLike | str, decimate: int = 10, jobs: int = 1,
           force: bool = False) -> ExportReport:
    """Export the MCAP logs under ``logs`` into the dataset ``dataset``
    (created if needed); see the module's docstring. ``jobs`` worker
    processes read and write logs in parallel; ``force`` re-exports every log."""
    t0 = time.perf_counter()
    src, dst = Path(logs), Path(dataset)
    if not src.exists():
        raise FileNotFoundError(f"{src} does not exist")
    dst.mkdir(parents=True, exist_ok=True)
    state = _load_state(dst)
    known: Dict[str, Any] = state["files"]
    report = ExportReport()
    todo: List[str] = []
    for p in find_logs(src):
        key = str(p.resolve())
        st = p.stat()
        old = known.get(key)
        if (not force and old and old["size"] == st.st_size and old["mtime_ns"] == st.st_mtime_ns
                and (old["status"] == "rejected" or (partition_dir(dst, ESTIMATES, old["robot"], old["date"],
                                                                   old["session"]) / f"{old['part']}.parquet").exists())):
            prev = PartResult(**{k: v for k, v in old.items() if k in PartResult.__dataclass_fields__})
            prev.file, prev.status = key, "unchanged" if old["status"] == "exported" else "rejected"
            prev.new = False
            report.files.append(prev)
            continue
        todo.append(key)
    # Each session's date is that of its first exported part.
    dates = {(v["robot"], v["session"]): v["date"] for v in known.values() if v["status"] == "exported"}
    results = _map(export_file, [(str(dst), f, decimate) for f in todo], jobs)
    touched = set()
    for r in results:
        res = PartResult(**r)
        old = known.get(res.file)
        if old and old["status"] == "exported" and (
                res.status != "exported" or (old["robot"], old["session"], old["date"], old["part"])
                != (res.robot, res.session, res.date, res.part)):
            _remove_outputs(dst, old)
            touched.add((old["robot"], old["session"]))
        if res.status == "exported":
            first = dates.setdefault((res.robot, res.session), res.date)
            if first != res.date:  # a later part of a session that began on an earlier day
                _move_part(dst, res, first)
                res.date = first
            touched.add((res.robot, res.session))
        known[res.file] = asdict(res)
        report.files.append(res)
    _save_json(dst, STATE_FILE, state)
    jobs_s = []
    for robot, session in sorted(touched):
        parts = [v for v in known.values() if v["status"] == "exported" and v["robot"] == robot
                 and v["session"] == session]
        if parts:
            jobs_s.append((str(dst), robot, session, parts[0]["date"], parts))
        else:
            for table in (SESSIONS,):
                f = partition_dir(dst, table, robot, dates.get((robot, session), ""), session) / "session.parquet"
                if f.exists():
                    f.unlink()
    report.sessions = _map(write_session, jobs_s, jobs)
    report.seconds = time.perf_counter() - t0
    _save_json(dst, REPORT_FILE, {"files": [asdict(f) for f in report.files],
                                  "sessions": [{k: v for k, v in s.items() if k != "metrics"} for s in report.sessions],
                                  "seconds": report.seconds})
    return report


def _move_part(dst: Path, res: PartResult, date: str) -> None:
    for table in (ESTIMATES, DECIMATED, DIAGNOSTICS):
        a = partition_dir(dst, table, res.robot or "", res.date or "", res.session or "") / f"{res.part}.parquet"
        if a.exists():
            b = partition_dir(dst, table, res.robot or "", date, res.session or "") / a.name
            b.parent.mkdir(parents=True, exist_ok=True)
            os.replace(a, b)


def _map(fn: Any, args: Sequence[Tuple[Any, ...]], jobs: int) -> List[Any]:
    if jobs <= 1 or len(args) <= 1:
        return [fn(*a) for a in args]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(fn, *a) for a in args]
        return [f.result() for f in futures]


# ---- command line -------------------------------------------------------------------------


def main(argv: Optional[Iterable[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="uhp", description="uhp-py command line")
    sub = ap.add_subparsers(dest="cmd", required=True)
    ex = sub.add_parser("export", help="MCAP logs -> hive-partitioned Parquet dataset (docs/dataset.md)")
    ex.add_argument("logs", help="an MCAP file or a directory tree of them")
    ex.add_argument("dataset", help="the dataset directory (created if needed)")
    ex.add_argument("--decimate", type=int, default=10, help="keep every Nth cycle in estimates_decimated (0: none)")
    ex.add_argument("--jobs", type=int, default=1, help="worker processes")
    ex.add_argument("--force", action="store_true", help="re-export every log")
    a = ap.parse_args(list(argv) if argv is not None else None)
    try:
        rep = export(a.logs, a.dataset, decimate=a.decimate, jobs=a.jobs, force=a.force)
    except (OSError, ValueError) as e:
        print(f"uhp export: {e}", file=sys.stderr)
        return 2
    for line in rep.lines():
        print(line, file=sys.stderr if not line[0].isdigit() else sys.stdout)
    # 1 when a log was rejected in this run (one rejected before and unchanged
    # since is still listed, but does not fail every later run).
    return 1 if any(f.new for f in rep.rejected) else 0


__all__ = ["export", "ExportReport", "PartResult", "LogRejected", "identify_log", "estimate_columns", "SCHEMA_VERSION",
           "TABLES", "FAULT_COUNTERS", "main"]

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
