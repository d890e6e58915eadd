"""Reliability and security: untrusted inputs, injected faults, long runs, kills.

Every input is untrusted: a recording from a colleague, a CSV from a logger, an I2C bus with a
loose wire. The tests here check that

* readers raise :class:`allan_ros.io.InputError` with one clear line, or return what is
  readable with a ``lost`` note; never another exception type, never a hang (every case runs
  under a SIGALRM guard), never an allocation sized by a claim in the file (tracemalloc);
* the MCAP fast path decodes exactly what rosbags' deserializer decodes (differential fuzzing);
* the driver, with 1 % of its transfers failing, FIFO overruns, a stuck output and chip resets
  over 10 simulated minutes, returns only samples the chip produced, counts every fault,
  re-initialises and keeps strictly increasing stamps; the node does too;
* the streaming analyzer survives 30 simulated minutes at 952 Hz of bursts, gaps and bad
  samples in flat memory and agrees with the offline analysis of the accepted samples;
* report files are replaced atomically (a writer killed with SIGKILL at random moments leaves
  the old or the new file, never half of one) and never land outside the output directory.

Longer versions: ``bench/soak_analyzer.py`` and ``bench/soak_driver.py``; ``@pytest.mark.slow``
tests run only with ``ALLAN_ROS_SLOW=1``.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import struct
import subprocess
import sys
import tempfile
import threading
import time
import tracemalloc
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from curve_helpers import assert_same_curve
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from allan_ros.base.samples import ImuSamples
from allan_ros.io import InputError, list_imu_topics, read_bag, read_csv
from allan_ros.io.bags import read_rosbags, typestore
from allan_ros.io.mcap_fast import read_mcap
from allan_ros.io.writers import imu_cdr_payloads, write_mcap, write_rosbag2
from allan_ros.lsm9ds1 import BusError, DriverConfig, LSM9DS1Driver
from allan_ros.lsm9ds1.bus import CountingBus
from allan_ros.lsm9ds1.sim import SimulatedLSM9DS1
from allan_ros.model.synth import NoiseSpec
from allan_ros.pipeline.pooling import pooled_oavar
from allan_ros.pipeline.segments import DetectorConfig, static_segments
from allan_ros.pipeline.streaming import StreamingAnalyzer
from allan_ros.pipeline.streaming_types import StopEvent, StreamingConfig
from allan_ros.report.write import safe_join, safe_name, write_outputs

ROOT = Path(__file__).resolve().parents[1]
IMU = "sensor_msgs/msg/Imu"
T0_NS = 1_700_000_000_000_000_000
SLOW = os.environ.get("ALLAN_ROS_SLOW") == "1"
slow = pytest.mark.skipif(not SLOW, reason="long version: set ALLAN_ROS_SLOW=1")


# =============================================================================================
# guards


class Hang(Exception):
    """Raised by :func:`deadline` when a call runs too long."""


@contextlib.contextmanager
def deadline(seconds: float) -> Iterator[None]:
    """Fail a block that runs longer than ``seconds`` (SIGALRM; main thread only)."""

    def on_alarm(signum: int, frame: Any) -> None:
        raise Hang(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def guarded(fn: Callable[..., Any], *args: Any, seconds: float = 10.0) -> tuple[str, Any]:
    """Run a reader: ('ok', result) or ('error', message of an InputError); anything else,
    or a hang, fails the test."""
    with deadline(seconds):
        try:
            return "ok", fn(*args)
        except InputError as exc:
            msg = str(exc)
            assert msg and "\n" not in msg, f"InputError message must be one line: {msg!r}"
            return "error", msg


def row_keys(s: ImuSamples) -> set[bytes]:
    """Bit patterns of (t, gyro, accel) rows, to check that nothing is made up."""
    a = np.hstack([s.t[:, None], s.gyro, s.accel]).astype(np.float64)
    return {r.tobytes() for r in np.ascontiguousarray(a)}


def make(n: int, seed: int = 0, frame_id: str = "imu_link") -> tuple[ImuSamples, np.ndarray]:
    rng = np.random.default_rng(seed)
    ns = T0_NS + np.arange(n, dtype=np.int64) * 2_500_000
    gyro = rng.normal(0.0, 0.01, (n, 3))
    accel = rng.normal(0.0, 0.05, (n, 3)) + [0.0, 0.0, 9.80665]
    t = (ns // 1_000_000_000).astype(np.float64) + (ns % 1_000_000_000) * 1e-9
    return ImuSamples(t, gyro, accel, frame_id), ns


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def only(result: dict) -> tuple[ImuSamples, dict]:
    assert len(result) == 1
    return next(iter(result.values()))


def top_records(raw: bytes) -> list[tuple[int, int, int]]:
    """(opcode, position, length) of the top-level records of an intact MCAP file."""
    out = []
    pos = 8
    while pos + 9 <= len(raw) - 8:
        op, ln = struct.unpack_from("<BQ", raw, pos)
        out.append((op, pos, ln))
        pos += 9 + ln
    return out


# ---------------------------------------------------------------------------------------------
# a minimal MCAP record builder (https://mcap.dev/spec), for inputs the mcap writer refuses


def _s(text: str | bytes) -> bytes:
    b = text.encode() if isinstance(text, str) else text
    return struct.pack("<I", len(b)) + b


def rec(op: int, body: bytes, length: int | None = None) -> bytes:
    return struct.pack("<BQ", op, len(body) if length is None else length) + body


def rec_header() -> bytes:
    return rec(0x01, _s("ros2") + _s("test"))


def rec_schema(sid: int = 1) -> bytes:
    text = typestore().generate_msgdef(IMU)[0].encode()
    return rec(0x03, struct.pack("<H", sid) + _s(IMU) + _s("ros2msg") + _s(text))


def rec_channel(cid: int = 1, sid: int = 1, topic: str = "/imu") -> bytes:
    return rec(0x04, struct.pack("<HH", cid, sid) + _s(topic) + _s("cdr") + struct.pack("<I", 0))


def rec_message(data: bytes, log_ns: int, cid: int = 1, seq: int = 0) -> bytes:
    return rec(0x05, struct.pack("<HIQQ", cid, seq, log_ns, log_ns) + data)


def rec_chunk(records: bytes, *, compression: str = "", usize: int | None = None,
              crc: int | None = None, data: bytes | None = None) -> bytes:
    if data is None:
        if compression == "zstd":
            import zstandard

            data = zstandard.ZstdCompressor().compress(records)
        elif compression == "lz4":
            import lz4.frame

            data = lz4.frame.compress(records)
        else:
            data = records
    usize = len(records) if usize is None else usize
    crc = zlib.crc32(records) if crc is None else crc
    body = struct.pack("<QQQI", 0, 0, usize, crc) + _s(compression) + struct.pack(
        "<Q", len(data)) + data
    return rec(0x06, body)


MAGIC = b"\x89MCAP0\r\n"


def mcap_file(*records: bytes, end: bool = True) -> bytes:
    tail = rec(0x0F, struct.pack("<I", 0)) + rec(0x02, struct.pack("<QQI", 0, 0, 0)) + MAGIC
    return MAGIC + rec_header() + b"".join(records) + (tail if end else b"")


def imu_payload(sec: int, nsec: int, fid: str, vals: np.ndarray, big: bool) -> bytes:
    v = np.asarray(vals, np.float64).reshape(1, 6)
    one = ImuSamples(np.zeros(1), v[:, :3], v[:, 3:], fid)
    pl = imu_cdr_payloads(one, stamps_ns=np.array([0]), big_endian=big)[0].copy()
    e = ">" if big else "<"
    pl[4:8] = np.frombuffer(struct.pack(e + "i", sec), np.uint8)
    pl[8:12] = np.frombuffer(struct.pack(e + "I", nsec), np.uint8)
    return pl.tobytes()


# =============================================================================================
# 1. differential fuzzing: fast path == rosbags deserializer

_FID = st.one_of(
    st.text(st.characters(blacklist_categories=("Cs",)), max_size=40),
    st.integers(0, 300).map(lambda k: "x" * k),
    st.integers(0, 300).map(lambda k: ("é" * k)[:k]),
)
_FLOAT = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64)
_MSG = st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(0, 2**32 - 1), _FID,
                 st.lists(_FLOAT, min_size=6, max_size=6), st.booleans(),
                 st.integers(0, 2**40))


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(msgs=st.lists(_MSG, min_size=1, max_size=80),
       chunk_size=st.sampled_from([64, 700, 5000, 1 << 20]),
       compression=st.sampled_from(["zstd", "lz4", "none"]),
       same_fid=st.booleans())
def test_fuzz_fast_path_equals_rosbags(msgs: list, chunk_size: int, compression: str,
                                       same_fid: bool) -> None:
    """Random valid Imu messages, many per chunk, mixed frame ids and endianness, any float
    (NaN, inf, subnormals, -0.0) and any stamp: bit-identical to rosbags."""
    from mcap.writer import CompressionType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE}[compression]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fz.mcap"
        with open(path, "wb") as f:
            w = Writer(f, chunk_size=chunk_size, compression=comp)
            w.start(profile="ros2")
            sid = w.register_schema(IMU, "ros2msg",
                                    typestore().generate_msgdef(IMU)[0].encode())
            cid = w.register_channel("/imu", "cdr", sid)
            for i, (sec, nsec, fid, vals, big, log) in enumerate(msgs):
                fid = msgs[0][2] if same_fid else fid
                w.add_message(cid, log_time=log, publish_time=log, sequence=i,
                              data=imu_payload(sec, nsec, fid, np.array(vals), big))
            w.finish()
        with deadline(30):
            fast, meta = only(read_mcap(path))
            ref, _ = only(read_rosbags(path))
    np.testing.assert_array_equal(bits(fast.t), bits(ref.t))
    np.testing.assert_array_equal(bits(fast.gyro), bits(ref.gyro))
    np.testing.assert_array_equal(bits(fast.accel), bits(ref.accel))
    assert fast.frame_id == ref.frame_id
    assert meta["n_fallback"] == sum(1 for m in msgs if m[4])   # big endian via rosbags
    assert meta["lost"] == [] and meta["n_lost_messages"] == 0


# ---------------------------------------------------------------------------------------------
# random bytes as a whole file, a chunk payload, a message payload


def _check_result(kind: str, value: Any) -> None:
    if kind == "ok":
        for s, meta in value.values():
            assert isinstance(s, ImuSamples)
            assert s.gyro.shape == (len(s), 3) and s.accel.shape == (len(s), 3)
            assert isinstance(meta["lost"], list)


def _read_fuzzed(raw: bytes) -> tuple[str, object]:
    """Write ``raw`` as an .mcap, read it and list its topics under a time limit; the read
    must end in a result or a clear error (_check_result). Returns the read's outcome."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "r.mcap"
        path.write_bytes(raw)
        kind, value = guarded(read_bag, path, seconds=10)
        _check_result(kind, value)
        guarded(list_imu_topics, path, seconds=10)
    return kind, value


@settings(max_examples=120, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(blob=st.binary(max_size=3000), where=st.sampled_from(["file", "file+magic", "chunk",
                                                              "zstd-chunk", "records",
                                                              "message"]))
def test_fuzz_random_bytes_never_crash(blob: bytes, where: str) -> None:
    if where == "file":
        raw = blob
    elif where == "file+magic":
        raw = MAGIC + blob
    elif where == "chunk":        # random records inside a well-framed chunk (CRC unchecked)
        raw = mcap_file(rec_schema(), rec_channel(), rec_chunk(blob, crc=0))
    elif where == "zstd-chunk":   # random bytes where the compressed data should be
        raw = mcap_file(rec_schema(), rec_channel(),
                        rec_chunk(b"", compression="zstd", usize=len(blob) * 3, data=blob))
    elif where == "records":      # random records outside chunks after valid ones
        raw = mcap_file(rec_schema(), rec_channel(), blob)
    else:                         # random bytes as the payload of Imu messages
        good = imu_payload(1, 2, "f", np.arange(6.0), False)
        recs = rec_message(good, 10) + rec_message(blob, 11) + rec_message(blob[:40], 12)
        raw = mcap_file(rec_schema(), rec_channel(), rec_chunk(recs, compression="zstd"))
    kind, value = _read_fuzzed(raw)
    if where == "message":
        assert kind == "ok"
        s, meta = only(value)
        assert len(s) + meta["n_lost_messages"] == 3      # each message read or counted
        assert s.gyro[0].tolist() == [0.0, 1.0, 2.0]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(records=st.lists(st.tuples(st.sampled_from([0x03, 0x04, 0x05, 0x06, 0x07, 0x0B]),
                                  st.binary(max_size=120)), min_size=1, max_size=12),
       in_chunk=st.booleans())
def test_fuzz_well_framed_records_with_random_bodies(records: list, in_chunk: bool) -> None:
    """Schema, channel, message, chunk and index records of the right framing but random
    content (string lengths, ids, sizes), inside a chunk or at the top level."""
    good = imu_payload(1, 2, "f", np.arange(6.0), False)
    body = b"".join(rec(op, b) for op, b in records) + rec_message(good, 99)
    raw = mcap_file(rec_schema(), rec_channel(),
                    rec_chunk(body, crc=0) if in_chunk else body)
    _read_fuzzed(raw)


# =============================================================================================
# 2. corrupt files


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ImuSamples, np.ndarray]:
    s, ns = make(4000, seed=21)
    path = write_mcap(tmp_path_factory.mktemp("rec") / "a.mcap", s, stamps_ns=ns,
                      chunk_size=20_000)
    return path, s, ns


def _check_subset(got: ImuSamples, meta: dict, s: ImuSamples) -> None:
    """What a corrupt file gives back was in the original; anything missing is noted."""
    keys = row_keys(s)
    made_up = [k for k in row_keys(got) if k not in keys]
    assert not made_up, f"{len(made_up)} samples not in the original recording"
    if len(got) < len(s):
        assert meta["lost"], "samples are missing but no 'lost' note says so"


def test_truncated_mcap_at_many_offsets(recording: tuple[Path, ImuSamples, np.ndarray],
                                        tmp_path: Path) -> None:
    path, s, _ns = recording
    raw = path.read_bytes()
    rng = np.random.default_rng(22)
    offsets = sorted(set(rng.integers(0, len(raw), 44).tolist()) | {0, 7, 8, 9, 20, 60})
    outcomes = {"ok": 0, "error": 0}
    for off in offsets:
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(raw[:off])
        kind, value = guarded(read_bag, cut, seconds=10)
        outcomes[kind] += 1
        if kind == "ok":
            got, meta = only(value)
            _check_subset(got, meta, s)
            np.testing.assert_array_equal(got.gyro, s.gyro[: len(got)])    # an exact prefix
        guarded(list_imu_topics, cut, seconds=10)
    assert len(offsets) >= 45 and outcomes["ok"] > 30


def test_truncated_uncompressed_chunk_keeps_its_complete_messages(tmp_path: Path) -> None:
    s, ns = make(3000, seed=23)
    path = write_mcap(tmp_path / "a.mcap", s, stamps_ns=ns, chunk_size=1 << 22,
                      compression="none")
    raw = path.read_bytes()
    for frac in (0.2, 0.5, 0.9):
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(raw[: int(len(raw) * frac)])
        kind, value = guarded(read_bag, cut)
        assert kind == "ok"
        got, meta = only(value)
        assert len(got) > 0.9 * frac * 3000 - 50            # nearly all complete messages
        _check_subset(got, meta, s)


def test_bit_flips_in_chunks_and_indexes(recording: tuple[Path, ImuSamples, np.ndarray],
                                         tmp_path: Path) -> None:
    path, s, _ns = recording
    raw = path.read_bytes()
    recs = top_records(raw)
    chunks = [(p, ln) for op, p, ln in recs if op == 0x06]
    index = [(p, ln) for op, p, ln in recs if op not in (0x01, 0x06)]   # indexes, summary
    assert len(chunks) >= 10 and index
    rng = np.random.default_rng(24)
    flips: list[int] = []
    for k in range(60):
        p, ln = (chunks if k % 2 == 0 else index)[rng.integers(0, len(chunks if k % 2 == 0
                                                                       else index))]
        # half in the record framing/header fields (most damaging), half anywhere in it
        span = min(9 + ln, 60) if k % 4 < 2 else 9 + ln
        flips.append(8 * (p + int(rng.integers(0, span))) + int(rng.integers(0, 8)))
    outcomes = {"ok": 0, "error": 0}
    for bit in flips:
        b = bytearray(raw)
        b[bit // 8] ^= 1 << (bit % 8)
        bad = tmp_path / "flip.mcap"
        bad.write_bytes(bytes(b))
        kind, value = guarded(read_bag, bad, seconds=10)
        outcomes[kind] += 1
        if kind == "ok":
            got, meta = only(value)
            _check_subset(got, meta, s)
        guarded(list_imu_topics, bad, seconds=10)
    assert outcomes["ok"] >= 40


def test_chunk_opcode_flips_never_lose_data_silently(
        recording: tuple[Path, ImuSamples, np.ndarray], tmp_path: Path) -> None:
    """A chunk whose opcode byte is damaged (each of the 8 single-bit flips) is reported."""
    path, s, _ns = recording
    raw = path.read_bytes()
    chunks = [p for op, p, _ln in top_records(raw) if op == 0x06]
    silent = []
    for bit in range(8):
        b = bytearray(raw)
        b[chunks[3]] ^= 1 << bit
        bad = tmp_path / "op.mcap"
        bad.write_bytes(bytes(b))
        kind, value = guarded(read_bag, bad, seconds=10)
        if kind == "ok":
            got, meta = only(value)
            assert not (row_keys(got) - row_keys(s))
            if len(got) < len(s) and not meta["lost"]:
                silent.append(f"opcode 0x{b[chunks[3]]:02x}: {len(s) - len(got)} lost")
    assert not silent, silent


def _peak_mb(fn: Callable[..., Any], *args: Any) -> tuple[float, tuple[str, Any]]:
    tracemalloc.start()
    try:
        out = guarded(fn, *args, seconds=20)
        peak = tracemalloc.get_traced_memory()[1] / 1e6
    finally:
        tracemalloc.stop()
    return peak, out


def test_huge_size_claims_are_never_allocated(tmp_path: Path) -> None:
    """Lengths and sizes in the file are bounded before anything is allocated."""
    import lz4.frame
    import zstandard

    good = imu_payload(1, 2, "imu", np.arange(6.0), False)
    msgs = b"".join(rec_message(good, 10 + i, seq=i) for i in range(50))
    head = rec_schema() + rec_channel()
    cases: dict[str, bytes] = {
        # a top-level record claiming 2**62 bytes (beyond the file)
        "record 2**62": mcap_file(head, rec(0x06, b"\0" * 100, length=2**62)),
        # a chunk header claiming 1 GiB uncompressed for a small zstd frame without a size
        "zstd usize 1 GiB": mcap_file(head, rec_chunk(
            msgs, compression="zstd", usize=(1 << 30) - 1,
            data=zstandard.ZstdCompressor(write_content_size=False).compress(msgs))),
        "lz4 usize 1 GiB": mcap_file(head, rec_chunk(
            msgs, compression="lz4", usize=(1 << 30) - 1, data=lz4.frame.compress(msgs))),
        # a truncated chunk whose header says 1 MB but whose zstd data is a decompression
        # bomb (300 MB of zeros; a whole chunk is bounded by MAX_CHUNK_BYTES)
        "zstd bomb in truncated chunk": mcap_file(head, rec_chunk(
            msgs, compression="zstd", usize=1 << 20,
            data=zstandard.ZstdCompressor(write_content_size=False).compress(
                msgs + bytes(300 << 20))))[:-60],
        # a message record and a string inside a chunk claiming huge lengths
        "message 2**61": mcap_file(head, rec_chunk(msgs + rec(0x05, b"\1\0" + b"\0" * 40,
                                                              length=2**61), crc=0)),
        "string 4 GiB": mcap_file(rec(0x03, struct.pack("<H", 1) + struct.pack("<I", 2**32 - 1)
                                      + b"x" * 50), rec_channel()),
        "message index 2**63": mcap_file(head, rec_chunk(msgs), rec(
            0x07, struct.pack("<HI", 1, 2**32 - 1) + b"\0" * 32)),
    }
    too_big = []
    for name, raw in cases.items():
        path = tmp_path / "huge.mcap"
        path.write_bytes(raw)
        peak, (kind, value) = _peak_mb(read_bag, path)
        if peak >= 64:
            too_big.append(f"{name}: peak allocation {peak:.0f} MB")
        if kind == "ok":
            got, meta = only(value)
            assert len(got) <= 50
            assert np.all(got.gyro == [0.0, 1.0, 2.0])
    assert not too_big, too_big


def test_sqlite_files_that_are_not_bags(tmp_path: Path) -> None:
    cases: list[Path] = []
    p = tmp_path / "other.db3"                  # a valid database of something else
    with sqlite3.connect(p) as db:
        db.execute("CREATE TABLE people (name TEXT, age INTEGER)")
        db.execute("INSERT INTO people VALUES ('x', 3)")
    cases.append(p)
    p = tmp_path / "lookalike.db3"              # rosbag2 table names, wrong columns
    with sqlite3.connect(p) as db:
        db.execute("CREATE TABLE topics (id INTEGER)")
        db.execute("CREATE TABLE messages (x BLOB)")
        db.execute("INSERT INTO messages VALUES (x'00')")
    cases.append(p)
    p = tmp_path / "garbage.db3"                # the magic, then noise
    p.write_bytes(b"SQLite format 3\x00" + np.random.default_rng(1).bytes(9000))
    cases.append(p)
    p = tmp_path / "empty.db3"
    p.write_bytes(b"")
    cases.append(p)
    d = tmp_path / "bagdir"                     # metadata.yaml naming a sqlite non-bag
    d.mkdir()
    (d / "x.db3").write_bytes((tmp_path / "other.db3").read_bytes())
    (d / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n"
        "  relative_file_paths: [x.db3]\n  duration: {nanoseconds: 0}\n"
        "  starting_time: {nanoseconds_since_epoch: 0}\n  message_count: 0\n"
        "  topics_with_message_count: []\n  compression_format: ''\n"
        "  compression_mode: ''\n")
    cases.append(d)
    # a real sqlite bag with its Imu message blobs replaced by garbage
    s, ns = make(200, seed=25)
    real = write_rosbag2(tmp_path / "real", s, stamps_ns=ns, storage="sqlite3")
    db3 = next(Path(real).glob("*.db3"))
    with sqlite3.connect(db3) as db:
        db.execute("UPDATE messages SET data = x'0001000000' WHERE id % 2 = 0")
    cases.append(Path(real))
    for c in cases:
        kind, value = guarded(read_bag, c, seconds=20)
        if kind == "ok":
            got, meta = only(value)
            _check_subset(got, meta, s)
            assert meta["n_lost_messages"] == 100 and len(got) == 100
    assert guarded(lambda: read_bag(cases[0]))[0] == "error"


def test_csv_ragged_and_garbage_rows(tmp_path: Path) -> None:
    head = "t,gx,gy,gz,ax,ay,az\n"
    rows = [f"{i * 0.01:.2f},0.1,0.2,0.3,0,0,9.8\n" for i in range(50)]
    cases = {
        "short row": head + "".join(rows[:10]) + "0.10,0.1,0.2\n" + "".join(rows[11:]),
        "long row": head + "".join(rows[:10]) + "0.10,1,2,3,4,5,6,7,8\n" + "".join(rows[11:]),
        "text cell": head + "".join(rows[:10]) + "0.10,abc,0,0,0,0,0\n" + "".join(rows[11:]),
        "empty lines": head + "\n\n".join(rows),
        "binary": head + "".join(rows[:5]) + "\x00\xff\x01garbage\n" + "".join(rows[5:]),
        "only header": head,
        "bom": "\ufeff" + head + "".join(rows),
        "huge line": head + "1" * 2_000_000 + "\n" + "".join(rows),
        "no numbers": "a,b\nc,d\n",
    }
    outcome = {}
    for name, text in cases.items():
        p = tmp_path / "x.csv"
        p.write_text(text, encoding="utf-8", errors="surrogateescape")
        kind, value = guarded(read_bag, p, seconds=20)
        guarded(read_csv, p, seconds=20)
        outcome[name] = kind
        if kind == "ok":
            got, meta = only(value)
            assert len(got) <= 50, name
            assert np.all(np.isfinite(got.gyro)) and np.all(np.isfinite(got.accel))
            if len(got) < 50:
                assert meta["lost"], name
        else:   # the message names the line
            assert "x.csv" in value, name
    # a byte-order mark (spreadsheet export) is not an error; a short or text row is
    assert outcome["bom"] == outcome["empty lines"] == "ok"
    assert outcome["short row"] == outcome["text cell"] == outcome["only header"] == "error"


def test_yaml_metadata_is_never_executed(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"
    d = tmp_path / "evil"
    d.mkdir()
    (d / "metadata.yaml").write_text(
        f"rosbag2_bagfile_information: !!python/object/apply:os.system ['touch {marker}']\n")
    kind, msg = guarded(read_bag, d)
    assert kind == "error" and not marker.exists()
    # alias expansion ("billion laughs") is not a hang
    lol = "a: &a ['x','x','x','x','x','x','x','x','x']\n" + "".join(
        f"{c}: &{c} [*{p},*{p},*{p},*{p},*{p},*{p},*{p},*{p},*{p}]\n"
        for p, c in zip("abcdefgh", "bcdefghi"))
    (d / "metadata.yaml").write_text(lol + "rosbag2_bagfile_information: *i\n")
    guarded(read_bag, d, seconds=20)


# =============================================================================================
# 3. driver fault injection


def run_faulty_driver(duration_s: float, seed: int, odr: float = 238.0) -> dict[str, Any]:
    """Drive a clockless simulated chip with 1 % failing transfers (half of them partial),
    forced FIFO overruns, stuck-output episodes and chip resets; return what happened."""
    noise = NoiseSpec(white=2e-3)
    sim = SimulatedLSM9DS1(seed=seed, record_times=True, gyro_noise=noise, accel_noise=noise)
    sim.nack_probability = 0.01
    sim.partial_probability = 0.5
    bus = CountingBus(sim)
    drv = LSM9DS1Driver(bus, DriverConfig(odr_hz=odr, burst_samples=8),
                        clock=lambda: sim.time, sleep=sim.advance)
    rng = np.random.default_rng(seed + 1)
    readings = []
    ev = {"overruns": 0, "overrun_samples": 0, "resets": 0, "stuck": 0, "errors": 0}
    reset_times: list[float] = []
    math_inf = float("inf")
    next_event, stuck_until = 5.0, math_inf
    while sim.time < duration_s:
        sim.advance(max(0.0, 0.02 + rng.normal(0.0, 0.004)))
        if sim.time > stuck_until:
            sim.set_stuck(False)
            stuck_until = math_inf
        if sim.time > next_event and stuck_until == math_inf:
            kind = int(rng.integers(0, 3))
            if kind == 0:     # lost samples (< stall timeout) and FIFO_SRC.OVRN
                k = int(rng.integers(1, 60))
                sim.force_overrun(k)
                ev["overruns"] += 1
                ev["overrun_samples"] += k
            elif kind == 1:   # brown-out: registers back to defaults
                sim.reset_chip()
                ev["resets"] += 1
                reset_times.append(sim.time)
            else:             # stuck output for 2 s (> stuck_samples = 200 at 238 Hz)
                sim.set_stuck(True)
                stuck_until = sim.time + 2.0
                ev["stuck"] += 1
            next_event = sim.time + rng.uniform(3.0, 15.0)
        try:
            readings.append(drv.read())
        except BusError:
            ev["errors"] += 1
    return {"sim": sim, "bus": bus, "drv": drv, "readings": readings, "events": ev,
            "reset_times": reset_times}


def test_driver_survives_faults_over_ten_simulated_minutes() -> None:
    out = run_faulty_driver(600.0, seed=31)
    sim, bus, drv, readings, ev = (out["sim"], out["bus"], out["drv"], out["readings"],
                                   out["events"])
    c = drv.counters
    cfg = drv.config
    assert ev["overruns"] >= 5 and ev["resets"] >= 5 and ev["stuck"] >= 5
    t = np.concatenate([r.imu.t for r in readings])
    assert t.size > 0.9 * 600 * 238
    assert np.all(np.diff(t) > 0), "stamps must be strictly increasing"
    # every returned sample is a whole sample the chip produced, in the chip's order
    gyro = np.concatenate([r.imu.gyro for r in readings])
    accel = np.concatenate([r.imu.accel for r in readings])
    raw = np.rint(np.hstack([gyro / cfg.gyro_scale, accel / cfg.accel_scale])).astype("<i2")
    popped = np.frombuffer(b"".join(sim.popped_rows), "<i2").reshape(-1, 6)
    pk = [r.tobytes() for r in popped]
    idx = np.empty(raw.shape[0], np.int64)
    ptr = 0
    for i, row in enumerate(raw):
        key = row.tobytes()
        while ptr < len(pk) and pk[ptr] != key:
            ptr += 1
        assert ptr < len(pk), f"sample {i} was never produced by the chip"
        idx[i] = ptr
        ptr += 1
    # every fault is counted
    assert c.bus_errors == bus.failures > 0.005 * sim.transfers
    assert c.fifo_overruns == ev["overruns"]
    assert c.stuck_events == ev["stuck"]
    assert c.reinits >= ev["resets"] + ev["stuck"]
    assert c.samples_lost > 0 and c.samples_dropped > 0
    assert c.samples + c.samples_dropped + c.samples_discarded + c.samples_stuck >= len(popped)
    # no stuck run longer than the detector allows gets through
    run_len = 1
    for a, b in zip(raw[:-1], raw[1:]):
        run_len = run_len + 1 if np.array_equal(a, b) else 1
        assert run_len < cfg.stuck_samples
    # re-initialised after each chip reset: samples flow again within a second
    reinit_t = [r.read_time for r in readings if r.reinitialized]
    for tr in out["reset_times"]:
        assert any(tr <= x < tr + 1.0 for x in reinit_t)
        after = [len(r.imu) for r in readings if tr + 1.0 < r.read_time < tr + 3.0]
        assert sum(after) > 0
    # the stamps keep the chip's sample grid: consecutive stamps are as many periods apart as
    # the chip's true sample times, within an initialisation epoch
    epoch = np.concatenate([np.full(len(r.imu), e) for r, e in
                            zip(readings, np.cumsum([r.reinitialized for r in readings]))])
    same = epoch[1:] == epoch[:-1]
    true_t = np.asarray(sim.popped_times)[idx]
    period = 1.0 / 238.0
    agree = np.rint(np.diff(true_t)[same] / period) == np.rint(np.diff(t)[same] / period)
    assert agree.mean() > 0.995


def test_driver_node_with_a_lossy_bus_keeps_publishing() -> None:
    rclpy = pytest.importorskip("rclpy", reason="needs rclpy")
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Imu

    from allan_ros.nodes.driver_node import LSM9DS1DriverNode

    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    try:
        node = LSM9DS1DriverNode(
            context=ctx,
            parameter_overrides=[Parameter("device", value="sim"),
                                 Parameter("odr_hz", value=238.0),
                                 Parameter("diagnostics_period_s", value=0.5),
                                 Parameter("sim_nack_probability", value=0.01)],
            cli_args=["--ros-args", "--params-file",
                      str(ROOT / "config" / "lsm9ds1_driver.yaml")])
        probe = rclpy.create_node("probe", context=ctx)
        imu: list[Any] = []
        diags: list[Any] = []
        probe.create_subscription(Imu, "imu/data_raw", imu.append, 1000)   # reliable
        probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 10)
        ex.add_node(node)
        ex.add_node(probe)
        # the executor spins in a thread as rclpy.spin() does for a user (a spin_once loop in
        # the test would hide an executor that never wakes); the test waits on counts
        spinner = threading.Thread(target=ex.spin, daemon=True)
        spinner.start()

        def bus_errors() -> int:
            vals = [int(v.value) for a in list(diags) for s in a.status for v in s.values
                    if v.key == "bus_errors"]
            return max(vals, default=0)

        end = time.monotonic() + 300.0        # only ends a test that would otherwise hang
        while time.monotonic() < end and not (len(imu) >= 1000 and bus_errors() > 0):
            time.sleep(0.01)
        got = list(imu)
        t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got])
        assert len(got) >= 1000
        assert np.all(np.diff(t) > 0), "stamps must be strictly increasing"
        assert bus_errors() > 0
        ex.remove_node(node)
        ex.remove_node(probe)
        node.destroy_node()
        probe.destroy_node()
    finally:
        ex.shutdown()
        rclpy.shutdown(context=ctx)


# =============================================================================================
# 4. analyzer soak


def soak_stream(minutes: float, fs: float, seed: int) -> tuple[ImuSamples, np.ndarray]:
    """A still IMU at ``fs`` with a 20 s motion burst every 5 min, a gap every 7 min and
    scattered NaN/inf samples (the accepted record), and the feed order with duplicated and
    late (out-of-order) samples inserted (indices into the record)."""
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * fs)
    t = 1.7e9 + np.arange(n) / fs
    for k in range(1, int(minutes / 7) + 1):            # gaps: 0.2 s of missing samples
        t[int(k * 7 * 60 * fs):] += 0.2
    gyro = rng.normal(0.0, 0.004, (n, 3)) + [0.01, -0.02, 0.005]
    accel = rng.normal(0.0, 0.02, (n, 3)) + [0.0, 0.0, 9.80665]
    for k in range(int(minutes / 5)):                   # motion bursts
        a, b = int((k * 5 + 2) * 60 * fs), int(((k * 5 + 2) * 60 + 20) * fs)
        ph = np.arange(b - a) / fs
        gyro[a:b, 2] += 1.5 * np.sin(2 * np.pi * 0.7 * ph)
        accel[a:b, 0] += 3.0 * np.sin(2 * np.pi * 1.3 * ph)
    bad = rng.choice(n, max(1, n // 20_000), replace=False)
    gyro[bad[::2], 0] = np.nan
    accel[bad[1::2], 2] = np.inf
    order = np.arange(n)
    dup = np.sort(rng.choice(n, n // 50_000, replace=False))
    late = np.sort(rng.choice(np.arange(1000, n), n // 50_000, replace=False))
    order = np.insert(order, dup + 1, dup)               # exact duplicates
    order = np.insert(order, np.searchsorted(order, late), late - 500)   # 0.5 s late
    return ImuSamples(t, gyro, accel), order


def test_analyzer_soak_thirty_simulated_minutes() -> None:
    fs = 952.0
    rec_, order = soak_stream(30.0, fs, seed=41)
    det = DetectorConfig(min_static_s=10.0)
    cfg = StreamingConfig(fs=fs, tau_max_s=20.0, points_per_decade=5, detector=det)
    an = StreamingAnalyzer(cfg)
    rng = np.random.default_rng(42)
    sizes: set[int] = set()
    stops: list[StopEvent] = []
    pos = 0
    warm = int(3 * 60 * fs)
    mem0 = mem1 = 0
    tracing = False
    # a hang guard, not a time budget: 1.7 M samples take about a minute of CPU, many on a
    # loaded machine (speed is bench_streaming.py's to measure)
    with deadline(1800):
        try:
            while pos < order.size:
                k = int(rng.integers(20, 3000))
                sel = order[pos:pos + k]
                pos += k
                for e in an.add(rec_.t[sel], rec_.gyro[sel], rec_.accel[sel]):
                    if isinstance(e, StopEvent):
                        stops.append(e)
                acc = an.gyro_accumulator
                if acc is not None:
                    sizes.add(acc.nbytes + an.accel_accumulator.nbytes)
                if not tracing and pos > warm:
                    tracemalloc.start()
                    tracing = True
                    mem0 = tracemalloc.get_traced_memory()[0]
            stops += an.flush()
            mem1 = tracemalloc.get_traced_memory()[0]
        finally:
            tracemalloc.stop()
    assert len(sizes) == 1, f"accumulator size changed: {sorted(sizes)}"
    growth = (mem1 - mem0) / 1e6
    assert growth < 2.0, f"memory grew by {growth:.1f} MB over the soak"
    c = an.counters
    n_bad = int((~(np.isfinite(rec_.gyro).all(1) & np.isfinite(rec_.accel).all(1))).sum())
    assert c.rejected_nan == n_bad
    assert c.rejected_duplicate + c.rejected_out_of_order == order.size - len(rec_)
    assert c.accepted == len(rec_) - n_bad
    assert c.gaps >= 4 and c.rate_changes == 0
    # the offline analysis of the accepted samples gives the same windows and curves
    segs = static_segments(rec_, det, fs=fs)
    whole = static_segments(rec_, det, fs=fs, split_gaps=False)   # the stops, gaps bridged
    assert [(e.t_start, e.t_end, e.n) for e in stops] == [
        (rec_.t[a], rec_.t[b - 1], b - a) for a, b in whole]
    assert len(whole) >= 10 and len(segs) > len(whole)
    for sensor, data in (("gyro", rec_.gyro), ("accel", rec_.accel)):
        res = getattr(an, f"{sensor}_result")()
        assert_same_curve(res, pooled_oavar(data, fs, an.m, segs).result(fs, an.m))


# =============================================================================================
# 5. durable output: a writer killed at random moments never leaves half a file

_WRITER = r"""
import json, os, sys
sys.path.insert(0, {root!r})
from allan_ros.report import write as report
target, mode = sys.argv[1], sys.argv[2]
def text(v):
    return json.dumps({{"version": v, "pad": [v] * 400_000}})
if mode == "naive":      # the protection removed: write the target in place
    def write(path, t):
        with open(path, "w") as fh:
            fh.write(t)
            fh.flush()
            os.fsync(fh.fileno())
else:
    write = report.atomic_write_text
texts = [text(0), text(1)]
print("ready", flush=True)
k = 0
while True:
    if mode == "outputs":
        rep = {{"schema": 1, "version": k % 2, "pad": [k % 2] * 200_000,
               "kalibr": {{"accelerometer_noise_density": 1e-3 + k % 2,
                          "accelerometer_random_walk": 1e-4, "gyroscope_noise_density": 1e-4,
                          "gyroscope_random_walk": 1e-5, "update_rate": 952.0,
                          "rostopic": "/imu"}}}}
        report.write_outputs(rep, target, plot=False)
    else:
        write(target, texts[k % 2])
    k += 1
"""


def _kill_writer(tmp: Path, mode: str, target: Path, rng: np.random.Generator) -> None:
    script = tmp / "writer.py"
    script.write_text(_WRITER.format(root=str(ROOT)))
    proc = subprocess.Popen([sys.executable, str(script), str(target), mode],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        time.sleep(float(rng.uniform(0.0, 0.25)))
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)


def _check_json(path: Path) -> str:
    if not path.exists():
        return "absent"
    try:
        doc = json.loads(path.read_text())
    except ValueError:
        return "torn"
    assert doc["version"] in (0, 1) and all(v == doc["version"] for v in doc["pad"])
    return "complete"


def test_atomic_write_survives_sigkill(tmp_path: Path) -> None:
    rng = np.random.default_rng(51)
    target = tmp_path / "report.json"
    seen = {"absent": 0, "complete": 0, "torn": 0}
    for _ in range(12):
        _kill_writer(tmp_path, "atomic", target, rng)
        seen[_check_json(target)] += 1
        assert [p.name for p in tmp_path.iterdir() if p.name == "report.json" or
                not (p.name.startswith(".report.json.") or p.name == "writer.py")] in (
                    [], ["report.json"])
    assert seen["torn"] == 0 and seen["complete"] >= 9


def test_the_kill_test_detects_a_non_atomic_writer(tmp_path: Path) -> None:
    """Control: with the protection removed (writing in place) a kill tears the file."""
    rng = np.random.default_rng(52)
    target = tmp_path / "report.json"
    for _ in range(15):
        _kill_writer(tmp_path, "naive", target, rng)
        if _check_json(target) == "torn":
            return
    pytest.fail("15 kills of a non-atomic writer never left a torn file")


def test_write_outputs_survives_sigkill(tmp_path: Path) -> None:
    rng = np.random.default_rng(53)
    out = tmp_path / "out"
    for _ in range(8):
        _kill_writer(tmp_path, "outputs", out, rng)
        rj, iy = out / "report.json", out / "imu.yaml"
        assert _check_json(rj) != "torn"
        if iy.exists():
            doc = yaml.safe_load(iy.read_text())
            assert doc["update_rate"] == 952.0 and doc["rostopic"] == "/imu"
            assert doc["accelerometer_noise_density"] in (1e-3, 1.001)
        if (out / "allan.csv").exists():
            assert (out / "allan.csv").read_text().startswith("sensor,axis")


# =============================================================================================
# 6. security: output names, paths

_EVIL = ["/../../etc/x", "../../../../tmp/x", "/etc/passwd", "..", ".", "", "a/../../b",
         "imu\x00.yaml", "\x00", "x" * 5000, "/" * 300, "~root/.ssh/authorized_keys",
         "C:\\Windows\\x", "..\\..\\x", "é/ü/\u202e/x", ".hidden", "-rf", "a" + "/.." * 100]


def test_safe_name_and_safe_join_never_escape(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    for name in _EVIL:
        slug = safe_name(name)
        assert slug and len(slug) <= 120 and slug not in (".", "..")
        assert all(ch.isalnum() or ch in "._-" for ch in slug) and "/" not in slug
        assert ".." not in slug and "\x00" not in slug
        target = safe_join(out, f"{slug}_report.json")
        assert target.parent == out.resolve()
        # raw, unsanitised names are refused when they leave the directory
        try:
            raw_target = safe_join(out, name)
        except ValueError:
            continue
        assert raw_target == out.resolve() or out.resolve() in raw_target.parents


def test_write_outputs_with_hostile_prefixes_stays_inside(tmp_path: Path) -> None:
    out = tmp_path / "a" / "out"
    rep = {"schema": 1, "sensors": {}, "kalibr": {
        "accelerometer_noise_density": 1e-3, "accelerometer_random_walk": 1e-4,
        "gyroscope_noise_density": 1e-4, "gyroscope_random_walk": 1e-5, "update_rate": 100.0,
        "rostopic": "/../../etc/x"}}
    for prefix in _EVIL:
        written = write_outputs(rep, out, prefix=prefix, plot=False)
        for p in written.values():
            assert Path(p).resolve().parent == out.resolve()
    outside = [p for p in tmp_path.rglob("*") if p.is_file() and out not in p.parents]
    assert outside == []
    # a symlink planted under a target name is replaced or refused, never followed
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    (out / "report.json").unlink()
    (out / "report.json").symlink_to(victim)
    with contextlib.suppress(ValueError):
        write_outputs(rep, out, plot=False)
    assert victim.read_text() == "keep"


def test_imu_yaml_round_trips_hostile_topic_names(tmp_path: Path) -> None:
    from allan_ros.report.write import kalibr_yaml

    for topic in ["/imu\nrostopic: /evil", "!!python/object/apply:os.system ['id']", "'\"#:"]:
        text = kalibr_yaml({"accelerometer_noise_density": 1e-3,
                            "accelerometer_random_walk": 1e-4, "gyroscope_noise_density": 1e-4,
                            "gyroscope_random_walk": 1e-5, "update_rate": 100.0,
                            "rostopic": topic})
        doc = yaml.safe_load(text)
        assert doc["rostopic"] == topic and len(doc) == 6


# =============================================================================================
# 7. the offline CLI on corrupt inputs: exit 2 and one line, never a traceback


def test_cli_corrupt_inputs_give_one_line_errors(
        recording: tuple[Path, ImuSamples, np.ndarray], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    from allan_ros.offline.cli import main

    path, _s, _ns = recording
    raw = path.read_bytes()
    cases = {
        "missing.mcap": None,
        "garbage.mcap": np.random.default_rng(61).bytes(5000),
        "magic-only.mcap": MAGIC,
        "cut30.mcap": raw[:30],
        "notabag.db3": b"SQLite format 3\x00" + bytes(3000),
        "ragged.csv": b"t,gx,gy,gz,ax,ay,az\n0,1,2\n1,2,3,4,5,6,7,8,9\nx,y\n",
        "empty.csv": b"",
    }
    out = tmp_path / "out"
    for name, data in cases.items():
        p = tmp_path / name
        if data is not None:
            p.write_bytes(data)
        with deadline(60):
            code = main([str(p), "--out", str(out), "--no-plot", "-q"])
        err = capsys.readouterr().err
        assert "Traceback" not in err, name
        assert code == 2, f"{name}: exit {code}: {err}"
        lines = [ln for ln in err.splitlines() if ln.startswith("allan_offline: error:")]
        assert len(lines) == 1, f"{name}: {err!r}"
    outside = [p for p in tmp_path.rglob("*") if p.is_file() and out not in p.parents
               and p.name not in cases]
    assert outside == []


def test_cli_hostile_topic_names_write_inside_out(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from allan_ros.offline.cli import main

    s, ns = make(30_000, seed=62)
    topics = {"/../../../x": s, "/abs/../../y": ImuSamples(s.t, s.gyro * 2, s.accel, "f")}
    path = write_mcap(tmp_path / "h.mcap", topics, stamps_ns={k: ns for k in topics})
    out = tmp_path / "d" / "out"
    with deadline(120):
        code = main([str(path), "--out", str(out), "--all-topics", "--no-plot", "-q",
                     "--min-static", "5"])
    err = capsys.readouterr().err
    assert "Traceback" not in err and code in (0, 1), err
    outside = [p for p in tmp_path.rglob("*") if p.is_file() and out not in p.parents
               and p != path]
    assert outside == []
    assert any(out.rglob("*report.json"))


@slow
def test_driver_survives_faults_for_a_simulated_hour() -> None:
    out = run_faulty_driver(3600.0, seed=33)
    drv, bus, ev = out["drv"], out["bus"], out["events"]
    c = drv.counters
    t = np.concatenate([r.imu.t for r in out["readings"]])
    assert np.all(np.diff(t) > 0)
    assert c.bus_errors == bus.failures
    assert c.fifo_overruns == ev["overruns"] and c.stuck_events == ev["stuck"]
    assert c.reinits >= ev["resets"] + ev["stuck"]


def test_outputs_get_the_mode_open_gives(tmp_path: Path) -> None:
    """Atomic writes end with the umask's mode (0644 under the usual 022), like ``open()``, not
    mkstemp's private 0600, so a rig's report is readable by the team that reads it."""
    import stat

    from allan_ros.report import write as report

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    written = report.atomic_write_text(tmp_path / "report.json", "{}")
    assert stat.S_IMODE(written.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)
