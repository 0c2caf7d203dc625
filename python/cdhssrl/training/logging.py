"""Run logs: a resumable CSV logger and a TensorBoard scalar writer without tensorboard.

:class:`CsvLogger` appends one row per call and flushes it; on resume it first drops the
rows logged after the resumed checkpoint's step, so a step never appears twice.

:class:`TensorBoardWriter` writes TensorBoard event files itself: a TFRecord stream
(per record: uint64 length, masked CRC-32C of the length, the data, masked CRC-32C of the
data) of ``Event`` protocol buffers (``wall_time`` double = 1, ``step`` int64 = 2,
``file_version`` string = 3 in the first event, ``summary`` = 5 holding
``Summary.Value{tag = 1, simple_value float = 2}``, ``session_log`` = 7). A resumed writer
opens a new file whose first event after the version is ``SessionLog{status: START}`` at
the resume step: TensorBoard then discards the older files' events from that step on.
"""

from __future__ import annotations

import csv
import io
import math
import os
import socket
import struct
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .._io import atomic_write_bytes

__all__ = ["CsvLogger", "TensorBoardWriter", "crc32c", "encode_event", "masked_crc32c"]


# ---------------------------------------------------------------------- CSV
class CsvLogger:
    """Rows of scalars in a CSV file, header from the first row's keys.

    Args:
        path: the CSV file (created with its folder).
        resume_step: when given and the file exists, rows whose ``step_key`` value is above
            it are removed first (and a torn last line from a killed process), and the
            existing header is kept.
        step_key: the column holding the step.
        extra: what to do with keys a later row has beyond the header: ``"raise"``
            (ValueError) or ``"ignore"`` (drop them). Missing keys are written empty.
    """

    def __init__(self, path: str | os.PathLike[str], *, resume_step: int | None = None,
                 step_key: str = "step", extra: str = "raise") -> None:
        if extra not in ("raise", "ignore"):
            raise ValueError(f"extra: expected 'raise' or 'ignore', got {extra!r}")
        self.path = Path(path)
        self.step_key = step_key
        self.extra = extra
        self.header: list[str] | None = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.exists():
            if resume_step is None:
                raise ValueError(f"{self.path}: exists; pass resume_step to continue it")
            self._truncate(int(resume_step))
        self._fh = open(self.path, "a", newline="", encoding="utf-8")  # noqa: SIM115

    def _truncate(self, resume_step: int) -> None:
        text = self.path.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):  # a row torn by a kill: drop it
            text = text[: text.rfind("\n") + 1]
        rows = list(csv.reader(io.StringIO(text)))
        if not rows:
            atomic_write_bytes(self.path, b"")
            return
        header, body = rows[0], rows[1:]
        if self.step_key not in header:
            raise ValueError(f"{self.path}: no {self.step_key!r} column to resume from")
        k = header.index(self.step_key)
        kept = [r for r in body if len(r) == len(header) and r[k] != "" and float(r[k]) <= resume_step]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        w.writerows(kept)
        atomic_write_bytes(self.path, buf.getvalue().encode("utf-8"))
        self.header = header

    def log(self, row: Mapping[str, Any]) -> None:
        """Appends a row (and flushes)."""
        if self.header is None:
            self.header = [str(k) for k in row]
            if self.step_key not in self.header:
                raise ValueError(f"{self.path}: the first row has no {self.step_key!r} key")
            self._write(self.header)
        unknown = [k for k in row if k not in self.header]
        if unknown and self.extra == "raise":
            raise ValueError(f"{self.path}: keys {unknown} are not in the header {self.header}")
        self._write([_cell(row.get(k)) for k in self.header])

    def _write(self, cells: list[Any]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        self._fh.write(buf.getvalue())  # one write per row: a kill tears at most the last one
        self._fh.flush()

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self) -> CsvLogger:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    return v


# ---------------------------------------------------------------------- CRC-32C
def _crc_table() -> list[int]:
    poly = 0x82F63B78  # Castagnoli, reflected
    table = []
    for n in range(256):
        c = n
        for _ in range(8):
            c = (c >> 1) ^ poly if c & 1 else c >> 1
        table.append(c)
    return table


_CRC_TABLE = _crc_table()


def crc32c(data: bytes) -> int:
    """CRC-32C (Castagnoli) of ``data`` (``crc32c(b"123456789") == 0xE3069283``)."""
    crc = 0xFFFFFFFF
    t = _CRC_TABLE
    for b in data:
        crc = t[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def masked_crc32c(data: bytes) -> int:
    """The TFRecord checksum: CRC-32C rotated right by 15 bits plus 0xA282EAD8."""
    crc = crc32c(data)
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def tfrecord(data: bytes) -> bytes:
    """One TFRecord: length, its masked CRC, the data, its masked CRC."""
    length = struct.pack("<Q", len(data))
    return length + struct.pack("<I", masked_crc32c(length)) + data + struct.pack("<I", masked_crc32c(data))


# ---------------------------------------------------------------------- protobuf
def _varint(n: int) -> bytes:
    if n < 0:
        n &= (1 << 64) - 1  # two's complement, as protobuf encodes negative int64
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _key(field: int, wire: int) -> bytes:
    return _varint((field << 3) | wire)


def _len_field(field: int, payload: bytes) -> bytes:
    return _key(field, 2) + _varint(len(payload)) + payload


def encode_event(wall_time: float, step: int, *, file_version: str | None = None,
                 scalars: Iterable[tuple[str, float]] = (), session_start: bool = False) -> bytes:
    """An ``Event`` protocol buffer with a version string, scalars or a SessionLog START."""
    out = _key(1, 1) + struct.pack("<d", float(wall_time))
    if step:
        out += _key(2, 0) + _varint(int(step))
    if file_version is not None:
        out += _len_field(3, file_version.encode("utf-8"))
    values = b"".join(
        _len_field(1, _len_field(1, tag.encode("utf-8")) + _key(2, 5) + struct.pack("<f", float(v)))
        for tag, v in scalars)
    if values:
        out += _len_field(5, values)
    if session_start:
        out += _len_field(7, _key(1, 0) + _varint(1))  # SessionLog.status = START
    return out


class TensorBoardWriter:
    """Scalars to ``<log_dir>/events.out.tfevents.<time>.<host>`` (flushed on each write).

    Args:
        log_dir: the folder (created).
        resume_step: when resuming, the checkpoint's step: a ``SessionLog START`` event at
            ``resume_step + 1`` makes TensorBoard drop older events from that step on.
    """

    FILE_VERSION = "brain.Event:2"

    def __init__(self, log_dir: str | os.PathLike[str], *, resume_step: int | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        host = "".join(c if c.isalnum() or c in "-_" else "_" for c in socket.gethostname()) or "host"
        now = time.time()
        name = f"events.out.tfevents.{int(now)}.{host}"
        k = 0
        while (self.log_dir / name).exists():  # two writers within one second
            k += 1
            name = f"events.out.tfevents.{int(now)}.{host}.{k}"
        self.path = self.log_dir / name
        self._fh = open(self.path, "ab")  # noqa: SIM115
        self._emit(encode_event(now, 0, file_version=self.FILE_VERSION))
        if resume_step is not None:
            self._emit(encode_event(now, int(resume_step) + 1, session_start=True))

    def _emit(self, event: bytes) -> None:
        self._fh.write(tfrecord(event))
        self._fh.flush()

    def add_scalars(self, step: int, scalars: Mapping[str, float], wall_time: float | None = None) -> None:
        """Writes one event with every finite scalar of ``scalars`` (tag -> value)."""
        vals = [(str(k), float(v)) for k, v in scalars.items()
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))]
        if vals:
            self._emit(encode_event(time.time() if wall_time is None else wall_time, int(step), scalars=vals))

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        self.add_scalars(step, {tag: value})

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self) -> TensorBoardWriter:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
