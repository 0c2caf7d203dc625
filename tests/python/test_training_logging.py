"""CsvLogger resume semantics and the dependency-free TensorBoard writer."""

from __future__ import annotations

import csv
import io
import struct

import pytest

from cdhssrl.training.logging import CsvLogger, TensorBoardWriter, crc32c, masked_crc32c


def _rows(path):
    return list(csv.DictReader(io.StringIO(path.read_text())))


def test_csv_header_append_and_resume_drops_later_rows(tmp_path) -> None:
    p = tmp_path / "log.csv"
    with CsvLogger(p, extra="ignore") as log:
        for s in (10, 20, 30, 40):
            log.log({"step": s, "loss": s / 10, "nan": float("nan")})
        log.log({"step": 50, "later_key": 1})  # extra keys dropped, missing cells empty
    with open(p, "a") as fh:
        fh.write("60,6.0")  # a row torn by a kill
    with pytest.raises(ValueError, match="exists"):
        CsvLogger(p)
    with CsvLogger(p, resume_step=30) as log:
        log.log({"step": 40, "loss": 4.5, "nan": 0.0})
    rows = _rows(p)
    assert [int(r["step"]) for r in rows] == [10, 20, 30, 40]
    assert rows[-1]["loss"] == "4.5" and rows[0]["nan"] == "nan"
    strict = CsvLogger(tmp_path / "c.csv")
    strict.log({"step": 1})
    with pytest.raises(ValueError, match=r"\['x'\] are not in the header"):
        strict.log({"step": 2, "x": 1})
    strict.close()


def test_crc32c_known_values() -> None:
    assert crc32c(b"123456789") == 0xE3069283
    assert crc32c(b"") == 0
    assert crc32c(bytes(32)) == 0x8A9136AA  # RFC 3720 test vector


# ---------------------------------------------------------------- an independent reader
def _varint(buf: bytes, i: int) -> tuple[int, int]:
    shift = n = 0
    while True:
        b = buf[i]
        i += 1
        n |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return n, i


def _fields(buf: bytes) -> list[tuple[int, object]]:
    out, i = [], 0
    while i < len(buf):
        key, i = _varint(buf, i)
        f, wire = key >> 3, key & 7
        if wire == 0:
            v, i = _varint(buf, i)
        elif wire == 1:
            v, i = struct.unpack_from("<d", buf, i)[0], i + 8
        elif wire == 5:
            v, i = struct.unpack_from("<f", buf, i)[0], i + 4
        elif wire == 2:
            n, i = _varint(buf, i)
            v, i = buf[i: i + n], i + n
        else:
            raise AssertionError(f"wire type {wire}")
        out.append((f, v))
    return out


def _masked(data: bytes) -> int:
    # Written independently of the module: bitwise CRC-32C, then the TFRecord mask.
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 & -(crc & 1))
    crc ^= 0xFFFFFFFF
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _read_events(path) -> list[dict]:
    data, i, events = path.read_bytes(), 0, []
    while i < len(data):
        (n,) = struct.unpack_from("<Q", data, i)
        assert struct.unpack_from("<I", data, i + 8)[0] == _masked(data[i: i + 8])
        body = data[i + 12: i + 12 + n]
        assert struct.unpack_from("<I", data, i + 12 + n)[0] == _masked(body)
        i += 16 + n
        ev: dict = {"step": 0, "scalars": {}}
        for f, v in _fields(body):
            if f == 1:
                ev["wall_time"] = v
            elif f == 2:
                ev["step"] = v
            elif f == 3:
                ev["file_version"] = v.decode()
            elif f == 5:
                for _, val in _fields(v):
                    d = dict(_fields(val))
                    ev["scalars"][d[1].decode()] = d[2]
            elif f == 7:
                ev["session_log"] = dict(_fields(v))
        events.append(ev)
    return events


def test_event_file_round_trip_with_own_reader(tmp_path) -> None:
    with TensorBoardWriter(tmp_path) as w:
        for s in range(1, 4):
            w.add_scalars(s * 10, {"train/loss": 1.0 / s, "val/SR": 0.25 * s, "skip": float("nan")})
        w.add_scalar("x", 2.0, 40)
    assert w.path.name.startswith("events.out.tfevents.")
    ev = _read_events(w.path)
    assert ev[0]["file_version"] == "brain.Event:2"
    assert [e["step"] for e in ev[1:]] == [10, 20, 30, 40]
    assert ev[2]["scalars"] == pytest.approx({"train/loss": 0.5, "val/SR": 0.5})
    assert "skip" not in ev[1]["scalars"]


def test_tensorboard_reads_the_files_and_purges_after_a_resume(tmp_path) -> None:
    event_accumulator = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")
    with TensorBoardWriter(tmp_path) as w:
        for s in (10, 20, 30, 40):
            w.add_scalar("loss", float(s), s)
    # The run is resumed from its checkpoint at step 20: steps 30 and 40 are logged again.
    with TensorBoardWriter(tmp_path, resume_step=20) as w2:
        for s in (30, 40, 50):
            w2.add_scalar("loss", float(s) + 0.5, s)
    assert _read_events(w2.path)[1]["session_log"] == {1: 1}
    acc = event_accumulator.EventAccumulator(str(tmp_path))
    acc.Reload()
    got = [(e.step, e.value) for e in acc.Scalars("loss")]
    assert got == [(10, 10.0), (20, 20.0), (30, 30.5), (40, 40.5), (50, 50.5)]


def test_masked_crc_matches_reference() -> None:
    assert masked_crc32c(b"abc") == _masked(b"abc")
