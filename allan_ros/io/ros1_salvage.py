"""Salvage of ROS 1 bags (format 2.0) whose index is missing or damaged: a recording cut short
by a crash, a full disk or an interrupted copy.

rosbags needs the index at the end of the file (``index_pos`` of the bag header record) and
refuses a bag without it. The records before it are self-describing, so this reader walks the
file from the start instead (format: http://wiki.ros.org/Bags/Format/2.0):

* every record is ``header_len`` (uint32 LE), header fields (``field_len`` uint32,
  ``name=value``; ``op`` the record type), ``data_len`` (uint32), data;
* the bag header record (``op`` 0x03) says where the index would be;
* chunk records (0x05, ``compression`` none, bz2 or lz4 frame, ``size`` uncompressed) hold
  connection records (0x07: ``conn``, ``topic``; data: the connection header with ``type``)
  and message data records (0x02: ``conn``, ``time`` = sec, nsec as two uint32);
* index data (0x04: ``conn``, ``count`` after each chunk) and chunk info (0x06) records are
  only used to count what a corrupt chunk held.

A chunk that is cut short is decompressed as far as its bytes go and its complete messages are
kept; a corrupt chunk is skipped (its index data records, if they follow, give the number of
messages lost). What was lost goes into the ``lost`` notes of the metadata, like the MCAP
salvage of :mod:`allan_ros.io.mcap_fast`. ``sensor_msgs/Imu`` payloads (header seq, stamp,
frame_id, then 37 float64) are decoded with numpy, grouped by message size.
"""

from __future__ import annotations

import bz2
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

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
    stamps_to_seconds,
)

MAGIC = b"#ROSBAG V2.0\n"
OP_MSG_DATA, OP_BAG_HEADER, OP_INDEX_DATA, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = (
    0x02, 0x03, 0x04, 0x05, 0x06, 0x07)
MAX_HEADER_BYTES = 1 << 20
"""Largest record header read; a larger length field is corruption."""
MAX_CHUNK_BYTES = 1 << 30
"""Largest chunk (compressed or uncompressed) allocated; larger claims are corruption."""
_ROS1_IMU = "sensor_msgs/Imu"
_GYRO = 13 * 8          # orientation (4) + its covariance (9), after the header
_ACCEL = _GYRO + 12 * 8  # angular_velocity (3) + its covariance (9)
_DOUBLES = 37 * 8


def reindex_hint(path: Path) -> str:
    """What to do when nothing can be read without the index."""
    return f"rebuild the index with 'rosbag reindex {path.name}' (ROS 1) and run again"


@dataclass
class _Scan:
    conns: dict[int, tuple[str, str]] = field(default_factory=dict)  # conn -> (topic, type)
    msgs: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)  # conn -> (ns, raw)
    lost: list[str] = field(default_factory=list)
    lost_count: dict[int, int] = field(default_factory=dict)   # conn -> known lost messages
    chunks: int = 0
    index_pos: int | None = None
    indexed: bool = False       # the scan reached the index section


def _fields(buf: bytes | memoryview) -> dict[str, bytes]:
    """``name=value`` fields of a record header (or of a connection header)."""
    out: dict[str, bytes] = {}
    pos, end = 0, len(buf)
    while pos + 4 <= end:
        (n,) = struct.unpack_from("<I", buf, pos)
        pos += 4
        if n > end - pos:
            raise ValueError("header field runs past the header")
        item = bytes(buf[pos:pos + n])
        pos += n
        key, sep, value = item.partition(b"=")
        if not sep:
            raise ValueError("header field without '='")
        out[key.decode("latin-1")] = value
    if pos != end:
        raise ValueError("trailing bytes in the header")
    return out


def _u32(f: dict[str, bytes], key: str) -> int:
    v = f.get(key)
    if v is None or len(v) != 4:
        raise ValueError(f"record header field {key!r} missing or not 4 bytes")
    return int(struct.unpack("<I", v)[0])


def _records(buf: bytes) -> Iterator[tuple[dict[str, bytes], bytes]]:
    """Records of a decompressed chunk; stops at the first incomplete one (ValueError)."""
    pos, end = 0, len(buf)
    while pos < end:
        if pos + 4 > end:
            raise ValueError("incomplete record")
        (hlen,) = struct.unpack_from("<I", buf, pos)
        if hlen > MAX_HEADER_BYTES or pos + 8 + hlen > end:
            raise ValueError("incomplete record")
        head = _fields(memoryview(buf)[pos + 4:pos + 4 + hlen])
        (dlen,) = struct.unpack_from("<I", buf, pos + 4 + hlen)
        start = pos + 8 + hlen
        if start + dlen > end:
            raise ValueError("incomplete record")
        yield head, buf[start:start + dlen]
        pos = start + dlen


def _decompress(kind: str, data: bytes, size: int, partial: bool) -> bytes:
    """A chunk's records; ``partial``: the chunk is cut short, return what its bytes give."""
    if kind == "none":
        return data
    if kind == "bz2":
        dec = bz2.BZ2Decompressor()
        out = dec.decompress(data, max_length=size + 1)
    elif kind == "lz4":
        import lz4.frame

        ldec = lz4.frame.LZ4FrameDecompressor()
        out = ldec.decompress(data, max_length=size + 1)
    else:
        raise ValueError(f"unknown compression {kind!r}")
    if len(out) > size:
        raise ValueError(f"chunk decompresses to more than its size field ({size} bytes)")
    if not partial and len(out) != size:
        raise ValueError(f"chunk decompresses to {len(out)} bytes, its size field says {size}")
    return bytes(out)


def _chunk(scan: _Scan, head: dict[str, bytes], data: bytes, where: str, partial: bool) -> None:
    kind = head.get("compression", b"none").decode("latin-1")
    size = _u32(head, "size")
    if size > MAX_CHUNK_BYTES:
        raise ValueError(f"chunk claims {size} bytes uncompressed")
    buf = _decompress(kind, data, size, partial)
    got = 0
    try:
        for rec, payload in _records(buf):
            op = rec.get("op", b"")
            if op == bytes([OP_CONNECTION]):
                _connection(scan, rec, payload)
            elif op == bytes([OP_MSG_DATA]):
                _message(scan, rec, payload)
                got += 1
    except ValueError as exc:
        if not partial:
            scan.lost.append(f"{where}: corrupt record in the chunk ({exc}): {got} messages "
                             "before it kept, the rest of the chunk skipped")
            return
    if partial:
        scan.lost.append(f"{where}: the file ends inside this chunk (truncated recording): "
                         f"{got} of its messages recovered, whatever was recorded after them "
                         "is lost (everything before is read)")


def _message(scan: _Scan, head: dict[str, bytes], data: bytes) -> None:
    conn = _u32(head, "conn")
    tv = head.get("time", b"")
    if len(tv) != 8:
        raise ValueError("message record without an 8-byte time field")
    sec, nsec = struct.unpack("<II", tv)
    scan.msgs.setdefault(conn, []).append((sec * 1_000_000_000 + nsec, data))


def _connection(scan: _Scan, head: dict[str, bytes], data: bytes) -> None:
    conn = _u32(head, "conn")
    topic = head.get("topic", b"").decode("utf-8", "replace")
    try:
        ch = _fields(data)
    except ValueError:
        ch = {}
    msgtype = ch.get("type", b"").decode("utf-8", "replace")
    scan.conns.setdefault(conn, (topic, msgtype))


def _record_head(scan: _Scan, fh: BinaryIO, size: int, pos: int,
                 where: str) -> tuple[dict[str, bytes], int, bool] | None:
    """Header fields, data length and ``partial`` (the data run past the end of the file) of the
    top-level record at ``pos``, read up to its data; None at the end of the file or where
    reading stops (the reason in the lost notes)."""
    raw = fh.read(4)
    if not raw:
        return None
    if len(raw) < 4:
        scan.lost.append(f"{where}: the file ends inside a record header (truncated "
                         "recording; everything before is read)")
        return None
    (hlen,) = struct.unpack("<I", raw)
    if hlen > MAX_HEADER_BYTES or hlen > size - pos - 4:
        if hlen > MAX_HEADER_BYTES:
            scan.lost.append(f"{where}: corrupt record header length {hlen}; reading "
                             "stopped (nothing after it can be located)")
        else:
            scan.lost.append(f"{where}: the file ends inside a record header "
                             "(truncated recording; everything before is read)")
        return None
    try:
        head = _fields(fh.read(hlen))
    except ValueError as exc:
        scan.lost.append(f"{where}: corrupt record header ({exc}); reading stopped")
        return None
    raw = fh.read(4)
    if len(raw) < 4:
        scan.lost.append(f"{where}: the file ends inside a record (truncated recording;"
                         " everything before is read)")
        return None
    (dlen,) = struct.unpack("<I", raw)
    partial = dlen > size - fh.tell()
    if dlen > MAX_CHUNK_BYTES:
        scan.lost.append(f"{where}: corrupt record length {dlen}; reading stopped")
        return None
    return head, dlen, partial


def _top_record(scan: _Scan, op: bytes, head: dict[str, bytes], data: bytes, where: str,
                pending: list[int]) -> list[int]:
    """A complete top-level record other than a chunk: the bag header, a connection, index data
    (counted as lost while ``pending``: after a corrupt chunk), chunk info or an unchunked
    message. Returns the new ``pending``."""
    try:
        if op == bytes([OP_BAG_HEADER]):
            v = head.get("index_pos", b"")
            scan.index_pos = int(struct.unpack("<Q", v)[0]) if len(v) == 8 else None
        elif op == bytes([OP_CONNECTION]):
            _connection(scan, head, data)
            scan.indexed = True
        elif op == bytes([OP_INDEX_DATA]) and pending:
            conn = _u32(head, "conn")
            scan.lost_count[conn] = scan.lost_count.get(conn, 0) + _u32(head, "count")
        elif op == bytes([OP_CHUNK_INFO]):
            scan.indexed = True
            pending = []
        elif op == bytes([OP_MSG_DATA]):       # unchunked bags are legal too
            _message(scan, head, data)
    except ValueError as exc:
        scan.lost.append(f"{where}: corrupt record ({exc}); skipped")
    return pending


def _scan(p: Path, progress: ProgressCallback | None) -> _Scan:
    scan = _Scan()
    size = p.stat().st_size
    pending: list[int] = []   # conns whose chunk was corrupt: index data counts are lost
    with open(p, "rb") as fh:
        if fh.read(len(MAGIC)) != MAGIC:
            raise InputError(f"{p}: not a ROS 1 bag (bad header, only bag format 2.0 is read)")
        while True:
            pos = fh.tell()
            where = f"record at byte {pos}"
            rec = _record_head(scan, fh, size, pos, where)
            if rec is None:
                break
            head, dlen, partial = rec
            op = head.get("op", b"")
            if op == bytes([OP_CHUNK]):
                scan.chunks += 1
                data = fh.read(dlen)
                cwhere = f"chunk {scan.chunks} (byte {pos})"
                try:
                    _chunk(scan, head, data, cwhere, partial)
                    pending = []
                except (ValueError, OSError, RuntimeError, EOFError) as exc:
                    scan.lost.append(f"{cwhere}: corrupt chunk ({exc}); skipped")
                    pending = [-1]
                if progress is not None:
                    progress(min(fh.tell(), size), size)
                if partial:
                    break
                continue
            data = fh.read(dlen)
            if partial:
                scan.lost.append(f"{where}: the file ends inside a record (truncated recording;"
                                 " everything before is read)")
                break
            pending = _top_record(scan, op, head, data, where, pending)
    if not scan.indexed and not scan.lost:
        scan.lost.append(f"the file ends after chunk {scan.chunks}, before the bag index "
                         "(truncated recording; everything before is read, whatever was "
                         "recorded after it is lost)")
    if progress is not None:
        progress(size, size)
    return scan


def _ros2_type(ros1: str) -> str:
    pkg, sep, name = ros1.partition("/")
    return f"{pkg}/msg/{name}" if sep and "/msg/" not in ros1 else ros1


def salvage_topics(path: str | os.PathLike[str]) -> dict[str, tuple[str, int]]:
    """``topic -> (ROS 2 message type, messages found)`` of a bag read without its index."""
    p = Path(path)
    scan = _scan(p, None)
    out: dict[str, tuple[str, int]] = {}
    for conn, (topic, ty) in scan.conns.items():
        n = len(scan.msgs.get(conn, ()))
        prev = out.get(topic, (_ros2_type(ty), 0))
        out[topic] = (prev[0], prev[1] + n)
    return out


def _decode(raws: list[bytes]) -> tuple[np.ndarray, ...]:
    """sec, nsec, gyro (n, 3), accel (n, 3), covariance[0] of gyro and accel, frame-id length
    and a decodable flag per message, of ROS 1 ``sensor_msgs/Imu`` payloads."""
    n = len(raws)
    sec = np.zeros(n, np.int64)
    nsec = np.zeros(n, np.int64)
    gyro = np.zeros((n, 3))
    accel = np.zeros((n, 3))
    cov = np.zeros((n, 2))
    ok = np.zeros(n, bool)
    lens = np.fromiter((len(r) for r in raws), np.int64, n)
    for size in np.unique(lens):
        idx = np.flatnonzero(lens == size)
        if size < 16 + _DOUBLES:
            continue
        block = np.frombuffer(b"".join(raws[i] for i in idx), np.uint8).reshape(idx.size, size)
        head = block[:, :16].copy().view("<u4")
        good = head[:, 3].astype(np.int64) + 16 + _DOUBLES == size
        if not good.any():
            continue
        sel = idx[good]
        off = int(size) - _DOUBLES
        dbl = block[good, off:].copy().view("<f8")
        sec[sel] = head[good, 1]
        nsec[sel] = head[good, 2]
        gyro[sel] = dbl[:, 13:16]
        accel[sel] = dbl[:, 25:28]
        cov[sel, 0] = dbl[:, 16]
        cov[sel, 1] = dbl[:, 28]
        ok[sel] = True
    return sec, nsec, gyro, accel, cov, ok


def salvage_ros1(
    path: str | os.PathLike[str],
    *,
    topic: TopicArg = None,
    time_base: str = "header",
    progress: ProgressCallback | None = None,
    why: str = "",
) -> dict[str, tuple[ImuSamples, RecordingMeta]]:
    """Read the Imu topics of a ROS 1 bag without its index (see the module docstring).

    Parameters and return value as :func:`allan_ros.io.read_bag`; ``reader`` is
    ``'ros1-salvage'``, ``why`` (rosbags' complaint about the index) goes into the notes.

    Raises
    ------
    InputError
        Not a bag, or no readable Imu message (the message names ``rosbag reindex``).
    """
    check_time_base(time_base)
    p = Path(path)
    scan = _scan(p, progress)
    hint = reindex_hint(p)
    reason = f" ({why})" if why else ""
    available: dict[str, str] = {}
    for t, ty in scan.conns.values():
        available.setdefault(t, IMU_TYPE if ty == _ROS1_IMU else _ros2_type(ty))
    if not any(ty == IMU_TYPE for ty in available.values()):
        tail = f"; {scan.lost[0]}" if scan.lost else ""
        raise InputError(f"{p}: the bag index is missing or damaged{reason} and no "
                         f"sensor_msgs/Imu connection was found in the readable part{tail}; "
                         f"{hint}")
    topics = select_topics(available, topic, p)
    note = (f"no usable bag index{reason}: the chunks were read in file order without it "
            f"({scan.chunks} found)")
    out: dict[str, tuple[ImuSamples, RecordingMeta]] = {}
    for t in topics:
        conns = [c for c, (tt, _ty) in scan.conns.items() if tt == t]
        rows = [m for c in conns for m in scan.msgs.get(c, ())]
        rows.sort(key=lambda r: r[0])            # log-time order, stable, as rosbags gives
        log_ns = np.fromiter((r[0] for r in rows), np.int64, len(rows))
        sec, nsec, gyro, accel, cov, ok = _decode([r[1] for r in rows])
        lost = list(scan.lost)
        n_bad = int(ok.size - np.count_nonzero(ok))
        if n_bad:
            lost.append(f"{n_bad} messages could not be decoded as sensor_msgs/Imu")
        known = sum(scan.lost_count.get(c, 0) for c in conns)
        if not np.any(ok):
            if topic == "*" and len(topics) > 1:
                continue
            tail = f"; {lost[0]}" if lost else ""
            raise InputError(f"{p}: topic {t!r} has no readable messages without the bag "
                             f"index{tail}; {hint}")
        frame_ids: list[str] = []
        for r, good in zip(rows, ok):
            if good and len(frame_ids) < 10:
                (flen,) = struct.unpack_from("<I", r[1], 12)
                fid = r[1][16:16 + flen].decode("utf-8", "replace")
                if fid not in frame_ids:
                    frame_ids.append(fid)
            if len(frame_ids) >= 10:
                break
        sec, nsec, gyro, accel, cov, log_ns = (
            a[ok] for a in (sec, nsec, gyro, accel, cov, log_ns))
        tt = stamps_to_seconds(sec, nsec) if time_base == "header" else ns_to_seconds(log_ns)
        notes = [note]
        if time_base == "header" and not np.any(sec) and not np.any(nsec):
            notes.append("all header stamps are zero; use time_base='log'")
        if len(frame_ids) > 1:
            notes.append(f"several frame ids on the topic: {frame_ids}")
        not_provided = [s for s, k in (("gyro", 0), ("accel", 1)) if np.all(cov[:, k] == -1.0)]
        samples = ImuSamples(tt, gyro, accel, frame_ids[0] if frame_ids else "")
        out[t] = (samples, {
            "path": str(p), "storage": "ros1", "topic": t, "msgtype": IMU_TYPE,
            "message_count": len(samples), "frame_id": frame_ids[0] if frame_ids else "",
            "frame_ids": frame_ids, "time_base": time_base, "reader": "ros1-salvage",
            "n_fallback": 0, "lost": lost, "n_lost_messages": int(known + n_bad),
            "notes": notes, "covariance_unset": not_provided,
        })
    if not out:
        raise InputError(f"{p}: no Imu topic has readable messages without the bag index; "
                         f"{hint}")
    return out


__all__ = ["reindex_hint", "salvage_ros1", "salvage_topics"]
