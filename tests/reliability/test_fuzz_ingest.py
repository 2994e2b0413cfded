"""Fuzzed trip logs: valid files broken the ways loggers break them, through the real ingest.

Each example writes one to three files (CSV, CSV.gz or Parquet) of valid
trips (``tests.factory.make_trip``), corrupts them, runs ``run.ingest`` into
a fresh database and checks the promises of the input contract
(``../shared/spec/trip_log_format.md``, "What bad input gets"):

- nothing escapes ``run.ingest`` and the exit code is 0 or 3;
- every row of every file is stored or counted as rejected: the file's rows
  as this test counts them (lines after the header, or the Parquet rows it
  wrote) equal ``ingested_files.rows_in = rows_stored + rows_rejected``, and
  the rejected rows are exactly those of the file's quarantine records plus
  the rows its stored trips dropped (cleaning events with action dropped);
- every quarantine record names the file, a known rule and a reason (and the
  trip when one is known), and is logged with the file and the rule;
- every stored trip is whole: its ``n_samples`` rows are in ``samples``.

Examples: ``EVPIPE_FUZZ_EXAMPLES`` (default 120, about a minute); the
examples are derandomised so every run (and CI) tries the same cases.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import polars as pl
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from pipeline import run
from pipeline.schema import CONTRACT_SAMPLE_COLUMNS
from pipeline.store.query import run_checks
from tests.factory import make_trip
from tests.reliability.helpers import NAMED_RULES, LogCapture, csv_bytes, q, write_log

N_EXAMPLES = int(os.environ.get("EVPIPE_FUZZ_EXAMPLES", "120"))
RAN = {"examples": 0, "files": 0, "rows": 0, "quarantined_files": 0, "rejected_rows": 0}

NUMERIC = [c for c, t in CONTRACT_SAMPLE_COLUMNS.items() if t == pl.Float64]
COLUMNS = list(CONTRACT_SAMPLE_COLUMNS)
JUNK = ["ERR", "", "1,5", "--", "NaN", "inf", "-inf", "1e999", "0x1F", "null", " 42 ", "١٢", "3.4.5"]
HUGE = [1e308, -1e308, 1e20, -1e20, 2.0**63, 5e-324]
WEIRD_IDS = [".", "..", ".hidden", "?", "", " ", "a/b", "x" * 300, "ümlaut", "'; drop table trips; --", "trip\ttab", "%2E"]

# One corruption: (name, column or None, seed for positions and values).
CORRUPTIONS = [
    "wrong_type", "drop_column", "rename_column", "nan_inf", "speed_mps", "current_reversed",
    "shuffle", "reverse", "duplicate_rows", "duplicate_timestamps", "local_time_naive", "local_time_offset",
    "huge", "empty", "null_keys", "weird_id", "bad_timestamps", "year_out_of_range", "column_type",
]
BYTE_CORRUPTIONS = ["none", "none", "none", "truncate", "non_utf8", "empty_bytes", "blank_lines", "bom", "crlf", "ragged"]


@st.composite
def file_spec(draw):
    fmt = draw(st.sampled_from(["csv", "csv.gz", "parquet"]))
    rows = draw(st.lists(st.sampled_from([0, 3, 12, 40, 80]), min_size=1, max_size=2))
    corruptions = draw(
        st.lists(st.tuples(st.sampled_from(CORRUPTIONS), st.sampled_from(COLUMNS), st.integers(0, 2**16)), max_size=2)
    )
    byte_corruption = draw(st.sampled_from(BYTE_CORRUPTIONS)), draw(st.integers(0, 2**16))
    return fmt, rows, corruptions, byte_corruption


def _pick(rng: np.random.Generator, n: int, share: float = 0.2) -> np.ndarray:
    return rng.random(n) < share if n else np.zeros(0, bool)


def corrupt_frame(frame: pl.DataFrame, name: str, col: str, seed: int, fmt: str) -> pl.DataFrame:
    """One corruption of a contract frame (timestamps still Datetime unless the corruption makes them text)."""
    rng = np.random.default_rng(seed)
    n = frame.height
    if col not in frame.columns:
        col = "speed_kmh" if "speed_kmh" in frame.columns else frame.columns[0]
    mask = pl.Series(_pick(rng, n))
    if name == "wrong_type":
        text = frame[col].cast(pl.String) if frame[col].dtype != pl.Datetime("us", "UTC") else frame[col].dt.strftime("%Y-%m-%dT%H:%M:%S%.3fZ")
        junk = pl.Series([JUNK[i] for i in rng.integers(0, len(JUNK), n)], dtype=pl.String)
        return frame.with_columns(pl.when(mask).then(junk).otherwise(text).alias(col))
    if name == "drop_column":
        return frame.drop(col)
    if name == "rename_column":
        new = [col.upper(), col + " ", " " + col, col.replace("_", "-"), col + "_2"][seed % 5]
        return frame.rename({col: new}) if new not in frame.columns else frame
    if name == "nan_inf" and col in NUMERIC:
        bad = pl.Series([[np.nan, np.inf, -np.inf][i] for i in rng.integers(0, 3, n)], dtype=pl.Float64)
        return frame.with_columns(pl.when(mask).then(bad).otherwise(pl.col(col)).alias(col))
    if name == "speed_mps" and "speed_kmh" in frame.columns and frame["speed_kmh"].dtype == pl.Float64:
        return frame.with_columns(pl.col("speed_kmh") / 3.6)
    if name == "current_reversed" and frame.schema.get("battery_current_a") == pl.Float64:
        return frame.with_columns(-pl.col("battery_current_a"))
    if name == "shuffle":
        return frame.sample(fraction=1.0, shuffle=True, seed=seed)
    if name == "reverse":
        return frame.reverse()
    if name == "duplicate_rows" and n:
        return pl.concat([frame, frame.sample(n=max(1, n // 4), seed=seed)], how="vertical_relaxed")
    if name == "duplicate_timestamps" and n and "timestamp" in frame.columns and "speed_kmh" in frame.columns and frame["speed_kmh"].dtype == pl.Float64:
        again = frame.sample(n=max(1, n // 4), seed=seed).with_columns(pl.col("speed_kmh") + 1.0)
        return pl.concat([frame, again], how="vertical_relaxed")
    if name in ("local_time_naive", "local_time_offset") and frame.schema.get("timestamp") == pl.Datetime("us", "UTC"):
        local = pl.col("timestamp").dt.convert_time_zone("Europe/Berlin")
        if fmt == "parquet":
            return frame.with_columns(local.dt.replace_time_zone(None) if name == "local_time_naive" else local)
        pattern = "%Y-%m-%d %H:%M:%S%.3f" if name == "local_time_naive" else "%Y-%m-%dT%H:%M:%S%.3f%:z"
        return frame.with_columns(local.dt.strftime(pattern))
    if name == "huge" and col in NUMERIC and frame[col].dtype == pl.Float64:
        big = pl.Series([HUGE[i] for i in rng.integers(0, len(HUGE), n)], dtype=pl.Float64)
        return frame.with_columns(pl.when(mask).then(big).otherwise(pl.col(col)).alias(col))
    if name == "empty":
        return frame.head(0)
    if name == "null_keys":
        key = ["vehicle_id", "trip_id"][seed % 2]
        if key in frame.columns:
            return frame.with_columns(pl.when(mask).then(None).otherwise(pl.col(key)).alias(key))
    if name == "weird_id":
        key = ["vehicle_id", "trip_id"][seed % 2]
        if key in frame.columns:
            return frame.with_columns(pl.lit(WEIRD_IDS[seed % len(WEIRD_IDS)], pl.String).alias(key))
    if name == "bad_timestamps" and "timestamp" in frame.columns:
        text = frame["timestamp"].dt.strftime("%Y-%m-%dT%H:%M:%S%.3fZ") if frame["timestamp"].dtype == pl.Datetime("us", "UTC") else frame["timestamp"].cast(pl.String)
        junk = pl.Series([["yesterday", "2026-13-01T00:00:00Z", "1700000000", "2026-03-01T25:00:00Z", ""][i] for i in rng.integers(0, 5, n)], dtype=pl.String)
        return frame.with_columns(pl.when(mask).then(junk).otherwise(text).alias("timestamp"))
    if name == "year_out_of_range" and frame.schema.get("timestamp") == pl.Datetime("us", "UTC"):
        text = frame["timestamp"].dt.strftime("%Y-%m-%dT%H:%M:%S%.3fZ")
        year = ["0000", "1800", "9999", "2300"][seed % 4]
        return frame.with_columns(pl.when(mask).then(text.str.replace(r"^\d{4}", year)).otherwise(text).alias("timestamp"))
    if name == "column_type" and fmt == "parquet":
        kind = seed % 4
        if kind == 0:
            return frame.with_columns(pl.lit(True).alias(col))
        if kind == 1:
            return frame.with_columns(pl.int_range(pl.len()).alias(col))
        if kind == 2:
            return frame.with_columns(pl.concat_list(pl.lit(1), pl.lit(2)).alias(col))
        return frame.with_columns(pl.col(col).cast(pl.String))
    return frame


def corrupt_bytes(data: bytes, name: str, seed: int) -> bytes:
    rng = np.random.default_rng(seed)
    if name == "truncate" and data:
        return data[: int(rng.integers(0, len(data)))]
    if name == "non_utf8" and data:
        out = bytearray(data)
        for pos in rng.integers(0, len(out), 5):
            if out[pos] not in b'\n,"':
                out[pos] = int(rng.integers(0x80, 0x100))
        return bytes(out)
    if name == "empty_bytes":
        return b""
    if name == "blank_lines":
        return data.replace(b"\n", b"\n\n", 3)
    if name == "bom":
        return b"\xef\xbb\xbf" + data
    if name == "crlf":
        return data.replace(b"\n", b"\r\n")
    if name == "ragged":
        lines = data.split(b"\n")
        for i in rng.integers(1, max(len(lines), 2), 3):
            if i < len(lines) and lines[i]:
                lines[i] = lines[i][: len(lines[i]) // 2] if rng.random() < 0.5 else lines[i] + b",x,y"
        return b"\n".join(lines)
    return data


def corrupt_parquet(path: Path, name: str, seed: int) -> bool:
    """Damage a Parquet file's bytes; returns whether its footer (and so its row count) survives."""
    rng = np.random.default_rng(seed)
    data = bytearray(path.read_bytes())
    if name == "truncate":
        path.write_bytes(bytes(data[: int(rng.integers(0, len(data)))]))
        return False
    if name == "empty_bytes":
        path.write_bytes(b"")
        return False
    footer_start = len(data) - 8 - int.from_bytes(data[-8:-4], "little")  # ... <footer> <4-byte length> PAR1
    if name == "non_utf8" and footer_start > 5:  # flip bytes in the data pages, before the footer
        for pos in rng.integers(4, footer_start, 4):
            data[pos] ^= 0xFF
        path.write_bytes(bytes(data))
    return True


def build_file(root: Path, index: int, spec) -> tuple[Path, int | None]:
    """Write one corrupted file; returns (path, rows as the test counts them, or None when unknowable)."""
    fmt, rows, corruptions, (byte_corruption, byte_seed) = spec
    frame = pl.concat(
        [make_trip(max(n, 2), vehicle_id=f"v{index}", trip_id=f"f{index}_t{k}", seed=7 * index + k).head(n) for k, n in enumerate(rows)],
        how="vertical_relaxed",
    )
    for name, col, seed in corruptions:
        frame = corrupt_frame(frame, name, col, seed, fmt)
        event(f"corruption: {name}")
    event(f"format: {fmt}, bytes: {byte_corruption}")
    path = root / f"log_{index}.{fmt}"
    if fmt == "parquet":
        n = write_log(path, frame)
        return path, (n if corrupt_parquet(path, byte_corruption, byte_seed) else None)
    data = corrupt_bytes(csv_bytes(frame), byte_corruption, byte_seed)
    return path, write_log(path, data)


@settings(max_examples=N_EXAMPLES, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(specs=st.lists(file_spec(), min_size=1, max_size=3))
def test_corrupted_logs_never_crash_and_every_row_is_accounted_for(specs):
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "logs"
        root.mkdir()
        expected = dict(build_file(root, i, spec) for i, spec in enumerate(specs))
        db = Path(tmp) / "fleet.duckdb"
        with LogCapture() as logs:
            summary = run.ingest(root, db, progress=False)  # no exception may escape
        assert summary.exit_code in (run.EXIT_OK, run.EXIT_PARTIAL)

        files = {p: (st_, r_in, r_st, r_un, r_rej) for p, st_, r_in, r_st, r_un, r_rej in q(db, "select source_file, status, rows_in, rows_stored, rows_unchanged, rows_rejected from ingested_files")}
        assert set(files) == {str(p) for p in expected}, "every file is recorded"
        quarantine = q(db, "select source_file, vehicle_id, trip_id, rule, reason, n_rows from quarantine")
        dropped = dict(
            q(
                db,
                """select e.source_file, sum(e.n_samples) from cleaning_events e
                   join trips t on t.vehicle_id = e.vehicle_id and t.trip_id = e.trip_id and t.source_file = e.source_file
                   where e.action = 'dropped' group by 1""",
            )
        )
        for path, n_rows in expected.items():
            status, rows_in, stored, unchanged, rejected = files[str(path)]
            if n_rows is not None:
                assert rows_in == n_rows, f"{path.name}: the reader counted {rows_in} rows, the file has {n_rows}"
            assert rows_in == stored + unchanged + rejected, f"{path.name}: rows in != stored + rejected"
            assert unchanged == 0  # a fresh database and unique trip keys
            q_rows = [r for r in quarantine if r[0] == str(path)]
            assert rejected == sum(r[5] for r in q_rows) + dropped.get(str(path), 0), f"{path.name}: rejected rows without a reason"
            if status == "quarantined":
                # one row for the file, or one per trip where the file still says which it holds
                assert stored == 0 and rejected == rows_in and len(q_rows) >= 1 and len({r[3] for r in q_rows}) == 1
                assert any(str(path) in m and q_rows[0][3] in m for m in logs.messages), "the log names the file and the rule"
            for _, vehicle_id, trip_id, rule, reason, _ in q_rows:
                assert rule in NAMED_RULES and reason
                if rule == "trip_too_short":
                    assert vehicle_id is not None and trip_id is not None
                    assert any(str(path) in m and f"{vehicle_id}/{trip_id}" in m and rule in m for m in logs.messages)
            RAN["files"] += 1
            RAN["rows"] += rows_in
            RAN["quarantined_files"] += status == "quarantined"
            RAN["rejected_rows"] += rejected

        for rule, detail in q(db, "select rule, detail from cleaning_events"):
            assert rule and detail, "every cleaning event names its rule and says what it did"
        if q(db, "select count(*) from trips")[0][0]:
            assert all(n == 0 for n in run_checks(db).values()), run_checks(db)  # whole trips, balanced runs
        (r_in, r_st, r_un, r_rej) = q(db, "select rows_in, rows_stored, rows_unchanged, rows_rejected from ingestion_runs")[0]
        assert r_in == r_st + r_un + r_rej == sum(f[1] for f in files.values())
    RAN["examples"] += 1


def test_zz_report_fuzz_figures():
    """Prints how many fuzz cases ran (the figure for docs/reliability.md); runs after the fuzz test."""
    print(f"\nfuzz: {RAN['examples']} examples, {RAN['files']} files, {RAN['rows']} rows, {RAN['quarantined_files']} files quarantined, {RAN['rejected_rows']} rows rejected")
    if RAN["examples"]:
        assert RAN["examples"] >= min(N_EXAMPLES, 50)
