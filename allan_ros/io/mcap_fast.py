"""Vectorised reader of ``sensor_msgs/msg/Imu`` from MCAP files (bare or rosbag2 directories).

How it works
------------
The file is read record by record (MCAP spec, https://mcap.dev/spec). Each Chunk record is
read whole (bounded: at most :data:`MAX_CHUNK_BYTES` compressed and uncompressed) into a
reused buffer, decompressed (zstd or lz4, the codecs the ``mcap`` package depends on; into a
reused buffer too for zstd) and CRC-checked in one worker thread (zstd, lz4 and zlib release
the GIL) while numpy decodes the previous chunk; at most ``_PREFETCH`` chunks are in flight.
Records outside chunks (unchunked files) are handled the same way in blocks of
:data:`BLOCK_BYTES`. The container side (record walk, decompression) is
:mod:`allan_ros.io.mcap_records`; the scan state that hands a chunk's records to the parsers and
decoders is :mod:`allan_ros.io.mcap_scan`.

The records of a chunk are located as runs of equal-length Message records (IMU messages of
one topic normally all have the same size, so a chunk is one run found with a few numpy
calls), and the CDR payloads of a run are decoded at once through a numpy structured dtype laid
over the buffer, written straight into output arrays that grow in place and start at the
message counts of the summary section (:mod:`allan_ros.io.mcap_imu`, which also describes the
CDR layout). Messages of other shapes (frame_ids of different lengths, interleaved topics) are
gathered field by field; big-endian CDR or unexpected sizes are decoded per message by
rosbags; what cannot be decoded at all is reported in the ``lost`` notes of the metadata, as
are truncated files and corrupt chunks (skipped; the message index records that follow a
corrupt chunk give the number of lost messages).

Messages come out in log-time order (stable, file order for ties), the order rosbags uses.
"""

from __future__ import annotations

import io
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np

from allan_ros.base.samples import ImuSamples
from allan_ros.io.common import (
    IMU_TYPE,
    InputError,
    ProgressCallback,
    RecordingMeta,
    TopicArg,
    check_time_base,
    ns_to_seconds,
    select_topics,
)
from allan_ros.io.mcap_imu import MAX_FRAME_IDS, Acc, Column
from allan_ros.io.mcap_records import (
    BLOCK_BYTES,
    MAGIC,
    MAX_CHUNK_BYTES,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    POOL_CHUNK_BYTES,
    REC,
    Buffer,
    BufferRing,
    Corrupt,
    Prepared,
    prepare_chunk,
    walk,
)
from allan_ros.io.mcap_scan import Scan, consume_chunk

_PREFETCH = 2  # chunks decompressed ahead (memory: that many chunks)


def _prefetch_thread() -> bool:
    """Decompress in a worker thread only when this process may run on two CPUs or more.

    Measured on 2 shared cores (bench/bench_read.py, README): the thread saves wall time when
    the second core is free and costs about 10 % CPU (hand-offs) when it is not.
    """
    try:
        return len(os.sched_getaffinity(0)) >= 2
    except (AttributeError, OSError):
        return (os.cpu_count() or 1) >= 2


class _Inline:
    """The executor interface of ThreadPoolExecutor, running each job at once (one CPU)."""

    def __enter__(self) -> _Inline:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def submit(self, fn: Any, *args: Any) -> Any:
        from concurrent.futures import Future

        fut: Future[Any] = Future()
        fut.set_result(fn(*args))
        return fut


def _scan_file(
    scan: Scan,
    path: Path,
    progress: ProgressCallback | None,
    done_before: int,
    total: int,
) -> None:
    """Scan one MCAP file into ``scan`` (chunks decompressed ahead in a worker thread)."""
    from concurrent.futures import Future, ThreadPoolExecutor

    scan.reset_file()
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    # one slot per chunk record, in file order: [usable (None until decoded), index entries]
    slots: list[list[Any]] = []
    pending: list[tuple[Future[Prepared] | Prepared, int, list[Any]]] = []
    # chunk j uses buffer j % n_buf: when it is read, chunk j - n_buf has been consumed
    n_buf = _PREFETCH + 1
    bodies, raws = BufferRing(n_buf), BufferRing(n_buf)

    def drain(keep: int) -> None:
        while len(pending) > keep:
            job, at, slot = pending.pop(0)
            prep = job.result() if isinstance(job, Future) else job
            slot[0] = consume_chunk(scan, prep)
            if progress is not None:
                progress(done_before + at, total)

    with f, (ThreadPoolExecutor(max_workers=1) if _prefetch_thread() else _Inline()) as pool:
        size = os.fstat(f.fileno()).st_size
        if f.read(8) != MAGIC:
            raise InputError(f"{path}: not an MCAP file (bad magic)")
        pos = 8
        ended = False
        while True:
            hdr = f.read(9)
            if len(hdr) < 9:
                drain(0)
                if hdr or not ended:
                    scan.lost.append(
                        f"{path.name}: file ends at byte {size} without a footer "
                        "(truncated recording; everything before is read)"
                    )
                break
            op, ln = REC.unpack(hdr)
            avail = size - pos - 9
            where = f"{path.name} @ byte {pos}"
            if ln > avail:
                drain(0)
                if op == OP_CHUNK and 0 < avail <= MAX_CHUNK_BYTES:
                    consume_chunk(scan, prepare_chunk(f.read(avail), where, claimed=ln))
                else:
                    scan.lost.append(
                        f"{where}: record (opcode 0x{op:02x}) claims {ln} bytes but only "
                        f"{max(avail, 0)} remain (truncated or corrupt file); reading stopped"
                    )
                break
            if op == OP_CHUNK:
                slot: list[Any] = [None, 0]
                slots.append(slot)
                j = (len(slots) - 1) % n_buf
                body: Buffer
                if ln > MAX_CHUNK_BYTES:
                    note = f"{where}: chunk of {ln} bytes over the limit; skipped"
                    pending.append((Prepared(where, note=note), pos + 9 + ln, slot))
                    f.seek(ln, io.SEEK_CUR)
                else:
                    if ln <= POOL_CHUNK_BYTES:
                        body = bodies.get(j, ln)
                        body = body[: f.readinto(body)]
                    else:
                        body = f.read(ln)
                    drain(_PREFETCH - 1)
                    pending.append((pool.submit(prepare_chunk, body, where, None, raws, j),
                                    pos + 9 + ln, slot))
                    del body
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                # records outside chunks: read a block and walk it like a chunk (in order)
                drain(0)
                f.seek(pos)
                blk = f.read(min(max(BLOCK_BYTES, 9 + ln), size - pos))
                u8 = np.frombuffer(blk, np.uint8)
                try:
                    runs, others, stop = walk(blk, u8, 0, len(blk))
                    scan.handle_others(blk, others)
                    scan.handle_messages(blk, u8, runs)
                except Corrupt as exc:
                    raise InputError(f"{where}: corrupt MCAP record ({exc})") from None
                pos += stop
                f.seek(pos)
                if progress is not None:
                    progress(done_before + pos, total)
                continue
            elif op == OP_MESSAGE_INDEX and slots:
                # only the entry count is needed (ln <= avail: the record is complete)
                head = f.read(min(ln, 6))
                if len(head) == 6:
                    (alen,) = struct.unpack_from("<I", head, 2)
                    slots[-1][1] += min(alen, ln - 6) // 16
                f.seek(ln - len(head), io.SEEK_CUR)
            elif op in (OP_DATA_END, OP_FOOTER):
                ended = True
                drain(0)
                if op == OP_FOOTER and pos + 9 + ln + 8 < size:
                    scan.lost.append(
                        f"{where}: footer record before the end of the file (corrupt file); "
                        f"the remaining {size - pos - 9 - ln} bytes are not read")
                break
            else:
                f.seek(ln, io.SEEK_CUR)
            pos += 9 + ln
            if progress is not None and not pending:
                progress(done_before + pos, total)
    # the message index records after an unusable chunk count the messages lost with it
    scan.n_lost += sum(cnt for ok, cnt in slots if ok is False)
    if progress is not None:
        progress(done_before + size, total)


def mcap_files(path: Path) -> list[Path]:
    """The MCAP files of a bare file or a rosbag2 directory, in recording order."""
    if path.is_dir():
        from allan_ros.io.bags import rosbag2_file_paths

        files = rosbag2_file_paths(path) if (path / "metadata.yaml").is_file() else []
        if not files:
            files = sorted(path.glob("*.mcap"))
        if not files:
            raise InputError(f"{path}: no .mcap file in the directory")
        for p in files:
            if not p.is_file():
                raise InputError(f"{path}: file {p.name} listed in metadata.yaml is missing")
        return files
    return [path]


def _scan(
    path: Path, *, decode: bool, progress: ProgressCallback | None,
    listed: dict[str, int] | None = None,
) -> Scan:
    """Scan every file of ``path``; ``listed``: message counts of the summary sections (the
    initial capacity of the output arrays, bounded by the file size: a count in the file is a
    hint, never trusted for an allocation it cannot back)."""
    files = mcap_files(path)
    sizes = [p.stat().st_size for p in files]
    total = int(sum(sizes))
    scan = Scan(decode=decode)
    bound = min(total // 16, _MAX_CAPACITY_HINT)
    scan.capacity = {t: min(n, bound) for t, n in (listed or {}).items() if n > 0}
    done = 0
    for p, s in zip(files, sizes):
        _scan_file(scan, p, progress, done, total)
        done += s
    if scan.unknown_channel_msgs:
        scan.lost.append(f"{scan.unknown_channel_msgs} messages on undeclared channels ignored")
    return scan


_MAX_CAPACITY_HINT = 1 << 25
"""At most this many rows are reserved up front from a summary's message count."""


def _finish(acc: Acc, time_base: str) -> tuple[ImuSamples, RecordingMeta]:
    """The samples of a topic in log-time order (stable: file order for equal log times)."""
    log_ns = acc.log_ns.take()  # the columns hold the messages in file order
    order: np.ndarray | None = None
    if log_ns.size > 1 and np.any(log_ns[1:] < log_ns[:-1]):
        order = np.argsort(log_ns, kind="stable")
        log_ns = log_ns[order]

    def take(col: Column) -> np.ndarray:
        a = col.take()
        return a if order is None else a[order]

    if time_base == "header":
        t = take(acc.t)
    else:
        acc.t = Column("<f8")
        t = ns_to_seconds(log_ns)
    del log_ns
    gyro = take(acc.gyro)
    accel = take(acc.accel)
    fid = acc.first[2] if acc.first is not None else ""
    samples = ImuSamples(t, gyro, accel, fid)
    notes: list[str] = []
    if time_base == "header" and not acc.stamps_nonzero:
        notes.append("all header stamps are zero; use time_base='log'")
    if acc.frame_id_mixed:
        notes.append(f"several frame ids on the topic: {acc.frame_ids}")
    fids = [fid] + [x for x in acc.frame_ids if x != fid]
    meta: RecordingMeta = {"frame_id": fid, "frame_ids": fids[:MAX_FRAME_IDS], "notes": notes}
    return samples, meta


def read_mcap(
    path: str | os.PathLike[str],
    *,
    topic: TopicArg = None,
    time_base: str = "header",
    progress: ProgressCallback | None = None,
) -> dict[str, tuple[ImuSamples, RecordingMeta]]:
    """Read Imu topics from a bare MCAP file or a rosbag2 directory with MCAP storage.

    Parameters and return value as :func:`allan_ros.io.read_bag`.

    Raises
    ------
    InputError
        Not an MCAP file, nothing readable, topic selection errors, or a selected topic without
        decodable messages.
    """
    check_time_base(time_base)
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file or directory")
    listed = _listed_counts(p)
    scan = _scan(p, decode=True, progress=progress, listed=listed)
    available = dict(scan.topic_types)
    for fp in mcap_files(p):   # a channel without messages is only in the summary
        for t, (ty, _n) in (_summary_topics(fp) or {}).items():
            available.setdefault(t, ty)
    try:
        topics = select_topics(available, topic, p)
    except InputError as exc:
        if scan.lost:
            raise InputError(f"{exc} [{scan.lost[0]}]") from None
        raise
    out: dict[str, tuple[ImuSamples, RecordingMeta]] = {}
    storage = "mcap" if p.is_file() else "rosbag2-mcap"
    for t in topics:
        acc = scan.acc.get(t, Acc())
        lost = list(scan.lost)
        n_lost = scan.n_lost + acc.n_undecodable
        if acc.n_undecodable:
            lost.append(f"{acc.n_undecodable} messages could not be decoded "
                        f"({acc.undecodable_reason})")
        # cross-check with the summary statistics: records skipped as unknown (a damaged
        # opcode) or a premature end would otherwise lose messages without a note
        missing = listed.get(t, -1) - acc.count - acc.n_undecodable
        if missing > 0 and (missing > scan.n_lost or not lost):
            lost.append(f"the summary lists {listed[t]} messages on {t}, "
                        f"{acc.count + acc.n_undecodable} found: {missing} missing "
                        "(corrupt or unreadable records skipped)")
            n_lost = max(n_lost, missing + acc.n_undecodable)
        if acc.count == 0:
            if topic == "*" and len(topics) > 1:
                continue
            if not lost and listed.get(t, 0) <= 0:
                raise InputError(f"{p}: topic {t!r} is empty (0 messages)")
            why = f"; {lost[-1]}" if lost else ""
            raise InputError(f"{p}: topic {t!r} has no readable messages{why}")
        samples, extra = _finish(acc, time_base)
        meta: RecordingMeta = {
            "path": str(p),
            "storage": storage,
            "topic": t,
            "msgtype": IMU_TYPE,
            "message_count": len(samples),
            "time_base": time_base,
            "reader": "fast" if acc.n_fallback == 0 else "fast+rosbags",
            "n_fallback": acc.n_fallback,
            "lost": lost,
            "n_lost_messages": int(n_lost),
        }
        meta.update(extra)
        out[t] = (samples, meta)
    if not out:
        raise InputError(f"{p}: no Imu topic has readable messages")
    return out


def _summary_topics(path: Path) -> dict[str, tuple[str, int]] | None:
    """Topics from the summary section of one MCAP file (None if it has none)."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size < 8 + 9 + 20 + 8 + 8:
                return None
            f.seek(size - 8 - 29)
            tail = f.read(37)
            if tail[-8:] != MAGIC or tail[0] != OP_FOOTER:
                return None
            summary_start, summary_offset_start = struct.unpack_from("<QQ", tail, 9)
            end = summary_offset_start or (size - 37)
            if summary_start == 0 or not (8 < summary_start <= end <= size - 37):
                return None
            if end - summary_start > MAX_CHUNK_BYTES:
                return None
            f.seek(summary_start)
            buf = f.read(end - summary_start)
    except OSError:
        return None
    scan = Scan(decode=False)
    stats: dict[int, int] | None = None
    pos = 0
    try:
        while pos + 9 <= len(buf):
            op, ln = REC.unpack_from(buf, pos)
            if pos + 9 + ln > len(buf):
                return None
            if op in (OP_SCHEMA, OP_CHANNEL):
                scan.handle_others(buf, [(op, pos, ln)])
            elif op == OP_STATISTICS and ln >= 46:
                (mlen,) = struct.unpack_from("<I", buf, pos + 9 + 42)
                stats = {}
                q = pos + 9 + 46
                stop = min(q + mlen, pos + 9 + ln)
                while q + 10 <= stop:
                    cid, c = struct.unpack_from("<HQ", buf, q)
                    stats[cid] = stats.get(cid, 0) + c
                    q += 10
            pos += 9 + ln
    except Corrupt:
        return None
    out: dict[str, tuple[str, int]] = {}
    for cid, (topic, msgtype, _enc) in scan.channels.items():
        n = -1 if stats is None else stats.get(cid, 0)
        prev = out.get(topic)
        if prev is not None and prev[1] >= 0 and n >= 0:
            n += prev[1]
        out[topic] = (msgtype, n)
    return out


def _listed_counts(path: Path) -> dict[str, int]:
    """Message counts per topic from the summary statistics of every file ({} if unknown)."""
    total: dict[str, int] = {}
    for fp in mcap_files(path):
        s = _summary_topics(fp)
        if s is None or any(n < 0 for _ty, n in s.values()):
            return {}
        for t, (_ty, n) in s.items():
            total[t] = total.get(t, 0) + n
    return total


def mcap_topics(
    path: str | os.PathLike[str], progress: ProgressCallback | None = None
) -> dict[str, tuple[str, int]]:
    """``topic -> (message type, count)`` from the summary sections, or from a full scan."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file or directory")
    files = mcap_files(p)
    merged: dict[str, tuple[str, int]] = {}
    for fp in files:
        s = _summary_topics(fp)
        if s is None:
            break
        for t, (ty, n) in s.items():
            old = merged.get(t)
            merged[t] = (ty, n if old is None else old[1] + n)
    else:
        if merged and all(n >= 0 for _ty, n in merged.values()):
            return merged
    scan = _scan(p, decode=False, progress=progress)
    return {t: (ty, scan.counts.get(t, 0)) for t, ty in scan.topic_types.items()}


__all__ = ["BLOCK_BYTES", "MAX_CHUNK_BYTES", "mcap_files", "mcap_topics", "read_mcap"]
