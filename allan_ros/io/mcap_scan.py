"""The scan state of the fast MCAP reader (:mod:`allan_ros.io.mcap_fast`) and what it does with
one chunk.

:class:`Scan` holds what a scan over one or more MCAP files has learnt (schemas, channels,
topic types, message counts, the per-topic output accumulators, the lost notes) and dispatches
the records of a decompressed chunk or block: Schema and Channel records to their parsers
(:mod:`allan_ros.io.mcap_records`), runs of Message records to the Imu decoders
(:mod:`allan_ros.io.mcap_imu`). :func:`consume_chunk` feeds it one prepared chunk. The file
loop that reads, prefetches and hands over the chunks is :mod:`allan_ros.io.mcap_fast`, which
also reads summary sections with a :class:`Scan`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from allan_ros.io.common import IMU_TYPE
from allan_ros.io.mcap_imu import Acc, Pieces, channels_of, decode_imu, decode_run
from allan_ros.io.mcap_records import (
    OP_SCHEMA,
    Buffer,
    Corrupt,
    Prepared,
    Run,
    parse_channel,
    parse_schema,
    run_positions,
    walk,
)

_MIN_RUN = 16
"""Runs of at least this many records are tried with the structured-dtype decoder."""


def _normalise_type(name: str) -> str:
    """'sensor_msgs/Imu' (ROS 1 style) -> 'sensor_msgs/msg/Imu'."""
    parts = name.split("/")
    if len(parts) == 2 and parts[0] and parts[1]:
        return f"{parts[0]}/msg/{parts[1]}"
    return name


@dataclass
class Scan:
    """State of a scan over one or more MCAP files."""

    decode: bool = True
    capacity: dict[str, int] = field(default_factory=dict)  # expected messages per topic
    schemas: dict[int, tuple[str, str]] = field(default_factory=dict)
    channels: dict[int, tuple[str, str, str]] = field(default_factory=dict)  # topic,type,enc
    topic_types: dict[str, str] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    acc: dict[str, Acc] = field(default_factory=dict)
    lost: list[str] = field(default_factory=list)
    n_lost: int = 0
    next_key: int = 0
    unknown_channel_msgs: int = 0

    def reset_file(self) -> None:
        self.schemas = {}
        self.channels = {}

    def handle_others(self, buf: Buffer, others: list[tuple[int, int, int]]) -> None:
        for op, pos, ln in others:
            start, end = pos + 9, pos + 9 + ln
            if op == OP_SCHEMA:
                sid, name, enc = parse_schema(buf, start, end)
                self.schemas[sid] = (name, enc)
            else:
                cid, sid, topic, enc = parse_channel(buf, start, end)
                name, senc = self.schemas.get(sid, ("", ""))
                msgtype = _normalise_type(name)
                self.channels[cid] = (topic, msgtype, enc)
                if topic not in self.topic_types or self.topic_types[topic] == "":
                    self.topic_types[topic] = msgtype
                self.counts.setdefault(topic, 0)

    def _acc(self, topic: str) -> Acc:
        acc = self.acc.get(topic)
        if acc is None:
            try:
                acc = Acc(self.capacity.get(topic, 0))
            except MemoryError:  # an implausible count in the summary: grow as we go
                acc = Acc(0)
            self.acc[topic] = acc
        return acc

    def handle_messages(self, buf: Buffer, u8: np.ndarray, runs: list[Run]) -> None:
        """Count and decode the Message records ``runs`` of one chunk or block.

        Runs of at least ``_MIN_RUN`` records of one Imu channel go through
        :func:`decode_run`; the other records through :meth:`_handle_positions`. The pieces of
        each topic are put back in file order before they are appended.
        """
        if not runs:
            return
        key0 = self.next_key
        pieces: dict[str, Pieces] = {}
        rest: list[Run] = []
        rest_keys: list[int] = []
        k = key0
        for run in runs:
            p0, st, n = run
            if n >= _MIN_RUN:
                chan = channels_of(buf, u8, p0, st, n)
                cid = int(chan[0])
                info = self.channels.get(cid)
                if info is not None and bool(np.all(chan == cid)):
                    topic, msgtype, enc = info
                    if self.decode and msgtype == IMU_TYPE and enc == "cdr":
                        got = decode_run(buf, u8, p0, st, n, k)
                        if got is not None:
                            acc = self._acc(topic)
                            self.counts[topic] = self.counts.get(topic, 0) + n
                            acc.note_frame_ids(got.frame_ids)
                            acc.candidate_first(*got.first)
                            pieces.setdefault(topic, Pieces()).add(*got.columns)
                            k += n
                            continue
            rest.append(run)
            rest_keys.append(k)
            k += n
        self.next_key = k
        if rest:
            mp = run_positions(rest)
            # file-order keys: run i holds rest_keys[i] + 0 .. n_i - 1
            sizes = np.array([n for _p, _s, n in rest], np.int64)
            starts = np.cumsum(sizes) - sizes
            keys = (np.repeat(np.asarray(rest_keys, np.int64) - starts, sizes)
                    + np.arange(mp.size, dtype=np.int64))
            self._handle_positions(buf, u8, mp, keys, pieces)
        for topic, pc in pieces.items():
            pc.flush(self.acc[topic])

    def _handle_positions(self, buf: Buffer, u8: np.ndarray, mp: np.ndarray,
                          keys: np.ndarray, pieces: dict[str, Pieces]) -> None:
        """Count and decode Message records at any positions ``mp`` (file-order ``keys``),
        channel by channel, gathering the fields (:func:`decode_imu`)."""
        chan = u8[mp + 9].astype(np.uint16) | (u8[mp + 10].astype(np.uint16) << 8)
        ids, cnt = np.unique(chan, return_counts=True)
        for cid, c in zip(ids.tolist(), cnt.tolist()):
            info = self.channels.get(cid)
            if info is None:
                self.unknown_channel_msgs += c
                continue
            topic, msgtype, enc = info
            self.counts[topic] = self.counts.get(topic, 0) + c
            if not self.decode or msgtype != IMU_TYPE:
                continue
            sel = mp if ids.size == 1 else mp[chan == cid]
            ksel = keys if ids.size == 1 else keys[chan == cid]
            acc = self._acc(topic)
            if enc != "cdr":
                acc.n_undecodable += c
                acc.undecodable_reason = f"message encoding {enc!r} is not cdr"
                continue
            decode_imu(buf, u8, sel, ksel, acc, pieces.setdefault(topic, Pieces()))


def consume_chunk(scan: Scan, prep: Prepared) -> bool:
    """Decode a prepared chunk into ``scan``. Returns False if the chunk was unusable."""
    if prep.raw is None:
        scan.lost.append(prep.note)
        return False
    raw = prep.raw
    prep.raw = None
    where = prep.where
    u8 = np.frombuffer(raw, np.uint8)
    n_before = scan.next_key
    try:
        runs, others, stop = walk(raw, u8, 0, len(raw))
        scan.handle_others(raw, others)
        scan.handle_messages(raw, u8, runs)
    except Corrupt as exc:
        scan.lost.append(f"{where}: corrupt record in chunk ({exc}); chunk skipped")
        return False
    if prep.claimed is not None:
        got = scan.next_key - n_before
        scan.lost.append(
            f"{where}: chunk record claims {prep.claimed} bytes but only {prep.blen} remain "
            f"(truncated file): {got} of its messages recovered, the rest up to log time "
            f"{prep.t1 * 1e-9:.3f} s lost"
        )
    elif stop != len(raw):
        scan.lost.append(f"{where}: unreadable records at the end of the chunk ignored")
    return True


__all__ = ["Scan", "consume_chunk"]
