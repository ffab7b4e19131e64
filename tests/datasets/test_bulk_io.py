"""Bulk MCAP I/O: vectorised protobuf wire bytes, whole-topic arrays, bulk-written datasets.

Every bulk path is checked against the message-by-message path it replaces: the same bytes
as ``SerializeToString``, the same arrays as ``kinect_arrays``/``leap_arrays``, the same
messages in a processed file, and a file the plain ``mcap`` library reads with CRCs.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, Literal, NoReturn

import numpy as np
import numpy.typing as npt
import pytest
from armcap.capture import SyntheticSession, record_session
from armcap.configs import CaptureConfig
from armcap.datasets import (
    TOPIC_KINECT_FRAMES,
    TOPIC_LEAP_FRAMES,
    TOPIC_SEGMENTS,
    ArmAngle,
    BodyFrame,
    DatasetReader,
    DatasetWriter,
    FusedJoints,
    KinectArrays,
    KinectFrame,
    LeapArrays,
    LeapFrame,
    Segment,
    Tcp,
    derived_topics,
    kinect_arrays,
    leap_arrays,
    recover,
)
from armcap.datasets._bulk_write import BulkWriter, message_records
from armcap.datasets._wire import (
    PAD_BYTES,
    WireFormatError,
    assemble,
    decode_fields,
    varint_piece,
)
from armcap.processing import process_file
from mcap.reader import make_reader
from mcap.records import Channel, Schema
from mcap.summary import Summary
from mcap_protobuf.decoder import DecoderFactory

# per topic (log time, publish time, bytes), metadata, attachments, per topic (schema, metadata)
_Contents = tuple[
    dict[str, list[tuple[int, int, bytes]]],
    dict[str, dict[str, str]],
    dict[str, bytes],
    dict[str, tuple[str, dict[str, str]]],
]

EDGE_TIMES = np.array([0, 1, 127, 128, 16_383, 16_384, -1, -(2**40), 2**62, 2**63 - 1])


def _rows(buf: npt.NDArray[np.uint8], offsets: npt.NDArray[np.int64]) -> list[bytes]:
    return [bytes(buf[offsets[i] : offsets[i + 1]]) for i in range(len(offsets) - 1)]


def test_derived_message_bytes_equal_protobuf_serialisation() -> None:
    rng = np.random.default_rng(0)
    n = EDGE_TIMES.size
    pos = rng.normal(size=(n, 25, 3))
    pos[2] = np.nan
    conf = rng.random((n, 25))
    conf[3] = 0.0
    flags = rng.integers(0, 4, (n, 25)).astype(np.uint8)
    body = rng.normal(size=(n, 4, 4))
    body_ok = rng.random(n) > 0.5
    tcp, quat = rng.normal(size=(n, 3)), rng.normal(size=(n, 4))
    tcp_ok = ~body_ok
    psi = np.array([0.0, -0.0, np.nan, 1.5, -np.pi, np.inf, 0.0, 2.0, 1e-300, 3.0])
    topics = derived_topics(
        EDGE_TIMES,
        positions_m=pos,
        confidence=conf,
        joint_flags=flags,
        body2frame=body,
        body_valid=body_ok,
        tcp_position_m=tcp,
        tcp_quat_wxyz=quat,
        tcp_valid=tcp_ok,
        arm_angle_rad=psi,
        arm_angle_reference="yumi",
    )
    expected = {
        FusedJoints: lambda i, t: FusedJoints(
            time_ns=t,
            positions_m=pos[i].ravel().tolist(),
            confidence=conf[i].tolist(),
            flags=flags[i].tobytes(),
            frame="kinect",
        ),
        BodyFrame: lambda i, t: BodyFrame(
            time_ns=t, body2frame=body[i].ravel().tolist(), valid=bool(body_ok[i]), frame="kinect"
        ),
        Tcp: lambda i, t: Tcp(
            time_ns=t, position_m=tcp[i].tolist(), quat_wxyz=quat[i].tolist(), valid=bool(tcp_ok[i])
        ),
        ArmAngle: lambda i, t: ArmAngle(
            time_ns=t, arm_angle_rad=psi[i], valid=bool(np.isfinite(psi[i])), reference="yumi"
        ),
    }
    for topic in topics:
        rows = _rows(*assemble(topic.pieces, n))
        for i, t in enumerate(EDGE_TIMES.tolist()):
            assert rows[i] == expected[topic.message_class](i, t).SerializeToString(), (
                topic.topic,
                i,
            )


def test_decode_fields_reads_back_varints_and_rejects_truncation() -> None:
    buf, offsets = assemble([varint_piece(1, EDGE_TIMES), varint_piece(7, EDGE_TIMES[::-1])], 10)
    padded = np.concatenate([buf, np.zeros(PAD_BYTES, np.uint8)])
    fields = decode_fields(padded, offsets[:-1], offsets[1:])
    where, first = fields.last(1, 0, 10)
    assert np.array_equal(first.view(np.int64), EDGE_TIMES)
    assert where[0] == -1  # time 0 is a proto3 default: not on the wire
    assert np.array_equal(fields.last(7, 0, 10)[1].view(np.int64), EDGE_TIMES[::-1])
    with pytest.raises(WireFormatError, match="past the end"):
        decode_fields(padded, offsets[:-1], offsets[1:] - 1)
    with pytest.raises(WireFormatError, match="wire type"):
        fields.select(1, 2)


def _kinect_frames(rng: np.random.Generator, n: int) -> list[Any]:
    out = []
    for i in range(n):
        msg = KinectFrame(device_time_ns=10**15 + i * 33_333_333, frame_index=i)
        if i % 3:
            msg.host_time_ns = 5 * 10**9 + i * 33_000_000
        ids = [] if i % 7 == 3 else [5] if i % 2 else [9, 5]  # body 5 in most frames
        for body_id in ids:
            pos = rng.normal(size=(25, 3))
            state = rng.integers(0, 3, 25).astype(np.uint8)
            pos[state == 0] = np.nan
            b = msg.bodies.add(
                body_id=body_id, positions_m=pos.ravel().tolist(), tracking_state=state.tobytes()
            )
            if body_id == 9:
                b.orientations_wxyz.extend(rng.normal(size=100).tolist())
        out.append(msg)
    return out


def _leap_frames(rng: np.random.Generator, n: int) -> list[Any]:
    out = []
    for i in range(n):
        msg = LeapFrame(device_time_ns=i * 9_000_000, frame_id=i)
        sides = [] if i % 5 == 0 else ["left", "right"] if i % 2 else ["right"]
        for k, side in enumerate(sides):
            h = msg.hands.add(
                hand_id=100 + 2 * i + k,
                side=side,
                confidence=float(rng.random()),
                finger_joints_m=rng.normal(size=75).tolist(),
                finger_tips_m=rng.normal(size=15).tolist(),
                pinch_strength=float(rng.random()) if i % 3 else 0.0,
                grab_strength=float(rng.random()),
            )
            for name in ("palm_position_m", "palm_normal", "direction"):
                getattr(h, name).extend(rng.normal(size=3).tolist())
            for name in ("palm_velocity_m_s", "wrist_m", "elbow_m"):
                getattr(h, name).extend([np.nan, 1.0, -0.0])
        out.append(msg)
    return out


@pytest.fixture
def raw_file(tmp_path: Path) -> Path:
    rng = np.random.default_rng(7)
    path = tmp_path / "raw.mcap"
    kin, leap = _kinect_frames(rng, 120), _leap_frames(rng, 400)
    with DatasetWriter(path, chunk_size_bytes=20_000, fsync=False) as w:
        items = [(33_000_000 * i + 7, TOPIC_KINECT_FRAMES, m) for i, m in enumerate(kin)]
        items += [(9_000_000 * i, TOPIC_LEAP_FRAMES, m) for i, m in enumerate(leap)]
        items[5] = (items[4][0] - 1, *items[5][1:])  # one Kinect frame out of log-time order
        for t, topic, msg in items:  # topic by topic: arrays must come out in log-time order
            w.write(topic, msg, log_time_ns=t, publish_time_ns=t + 3)
    return path


def _assert_same(a: KinectArrays | LeapArrays, b: KinectArrays | LeapArrays) -> None:
    for name in a.__slots__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape, name
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            assert x == y, name


@pytest.mark.parametrize(("body_id", "side"), [(None, None), (9, "left"), (5, "right")])
def test_bulk_arrays_equal_message_by_message_arrays(
    raw_file: Path, body_id: int | None, side: Literal["left", "right"] | None
) -> None:
    with DatasetReader(raw_file) as reader:
        assert reader.bulk_readable and reader.info.chunk_count > 3
        kinect, leap = reader.read_raw_arrays(body_id=body_id, side=side)
        assert leap is not None
        slow_k = kinect_arrays(
            list(reader.messages(TOPIC_KINECT_FRAMES)), body_id=body_id, path=raw_file
        )
        slow_l = leap_arrays(list(reader.messages(TOPIC_LEAP_FRAMES)), side=side)
        _assert_same(kinect, slow_k)
        _assert_same(leap, slow_l)
        _assert_same(reader.read_kinect_arrays(body_id=body_id), slow_k)
        _assert_same(reader.read_leap_arrays(side=side), slow_l)
    assert kinect.body_id == (5 if body_id is None else body_id)
    assert np.all(np.diff(kinect.times_ns) >= 0)
    has_9 = body_id == 9
    expected = sum(1 for i in range(120) if i % 7 != 3 and not (has_9 and i % 2))
    assert kinect.present.sum() == expected
    assert leap.present.sum() == (sum(1 for i in range(400) if i % 5 and (side != "left" or i % 2)))


def test_unexpected_layout_falls_back_to_message_decoding(tmp_path: Path) -> None:
    path = tmp_path / "odd.mcap"
    with DatasetWriter(path, fsync=False) as w:
        for i in range(5):
            msg = KinectFrame(device_time_ns=i, frame_index=i)
            n_joints = 24 if i == 2 else 25  # one body of another size
            msg.bodies.add(
                body_id=1, positions_m=[0.5] * (3 * n_joints), tracking_state=bytes([2] * n_joints)
            )
            w.write(TOPIC_KINECT_FRAMES, msg, log_time_ns=i)
    with DatasetReader(path) as reader, pytest.raises(ValueError, match="reshape|broadcast"):
        reader.read_kinect_arrays()  # the old path's error, not a silently wrong array


def test_bulk_writer_chunks_are_readable_by_mcap_with_crcs(tmp_path: Path) -> None:
    path = tmp_path / "bulk.mcap"
    n = 3000
    t = np.arange(n, dtype=np.int64) * 1000 + 5
    seg = [Segment(index=i, start_ns=int(t[i]), end_ns=int(t[i]) + 9, label="r") for i in range(n)]
    data = [np.frombuffer(s.SerializeToString(), np.uint8) for s in seg]
    width = max(d.size for d in data)
    mat = np.zeros((n, width), np.uint8)
    lens = np.array([d.size for d in data])
    for i, d in enumerate(data):
        mat[i, : d.size] = d
    from armcap.datasets import file_descriptor_set
    from armcap.datasets._wire import Piece

    with path.open("wb") as f:
        w = BulkWriter(f, chunk_size_bytes=10_000, library="test")
        w.add_metadata("armcap.session", {"subject": "x"})
        fds = file_descriptor_set(Segment).SerializeToString()
        w.add_schema(Schema(id=1, name="armcap.v1.Segment", encoding="protobuf", data=fds))
        w.add_channel(
            Channel(
                id=1, topic=TOPIC_SEGMENTS, message_encoding="protobuf", schema_id=1, metadata={}
            )
        )
        records, offsets = message_records(1, t, t + 1, [Piece(mat, lens)])
        w.add_messages(1, records, offsets, t)
        w.finish()
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        got = [
            (m.log_time, m.publish_time, p.index) for _, _, m, p in reader.iter_decoded_messages()
        ]
        summary = reader.get_summary()
    assert got == [(int(t[i]), int(t[i]) + 1, i) for i in range(n)]
    assert summary is not None
    assert len(summary.chunk_indexes) > 5
    with DatasetReader(path) as ds_reader:
        assert ds_reader.info.topics[TOPIC_SEGMENTS].messages == n
        window = list(ds_reader.messages(TOPIC_SEGMENTS, start_ns=int(t[100]), end_ns=int(t[200])))
        assert [m.message.index for m in window] == list(range(100, 200))


@pytest.fixture(scope="module")
def synthetic_raw(tmp_path_factory: pytest.TempPathFactory) -> tuple[SyntheticSession, Path]:
    from armcap.capture import generate_session
    from armcap.configs import SyntheticConfig

    s = generate_session(SyntheticConfig(duration_s=6.0, seed=2))
    path = tmp_path_factory.mktemp("bulk") / "raw.mcap"
    record_session([s.kinect_source(), s.leap_source()], path, config=CaptureConfig(fsync=False))
    return s, path


def _messages(path: Path) -> _Contents:
    with DatasetReader(path) as reader:
        return (
            {
                t: [
                    (m.log_time_ns, m.publish_time_ns, m.message.SerializeToString())
                    for m in reader.messages(t)
                ]
                for t in reader.topics
            },
            {k: dict(v) for k, v in reader.metadata.items()},
            reader.attachments(),
            {t: (i.schema_name, dict(i.channel_metadata)) for t, i in reader.info.topics.items()},
        )


def test_bulk_processed_file_equals_message_by_message_file(
    synthetic_raw: tuple[SyntheticSession, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    s, raw = synthetic_raw
    fast, slow = tmp_path / "fast.mcap", tmp_path / "slow.mcap"
    kwargs: dict[str, Any] = {
        "leap2kinect": s.truth.leap2kinect,
        "fsync": False,
        "calibration_toml": "x = 1\n",
    }
    result = process_file(raw, fast, **kwargs)
    with monkeypatch.context() as m:
        m.setattr(DatasetReader, "bulk_readable", property(lambda self: False))
        process_file(raw, slow, **kwargs)
    a, b = _messages(fast), _messages(slow)
    assert a == b
    assert len(a[0]["/fused/joints"]) == len(result) == len(s.kinect)
    with fast.open("rb") as f:  # the plain mcap library, CRCs checked, schemas from the file
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        n = sum(1 for _ in reader.iter_decoded_messages())
    assert n == sum(len(v) for v in a[0].values())


def test_processing_a_processed_dataset_replaces_its_derived_topics(
    synthetic_raw: tuple[SyntheticSession, Path], tmp_path: Path
) -> None:
    s, raw = synthetic_raw
    kwargs: dict[str, Any] = {"leap2kinect": s.truth.leap2kinect, "fsync": False}
    once, twice = tmp_path / "once.mcap", tmp_path / "twice.mcap"
    process_file(raw, once, **kwargs)
    process_file(once, twice, **kwargs)
    a, b = _messages(once), _messages(twice)
    assert {t: len(v) for t, v in a[0].items()} == {t: len(v) for t, v in b[0].items()}
    assert a[0] == b[0]


def _copy_without_summary(src: Path, dst: Path, *, chunk_index_only: bool = False) -> None:
    from mcap.writer import IndexType, Writer

    with src.open("rb") as f, dst.open("wb") as out:
        reader = make_reader(f)
        w = Writer(
            out,
            index_types=(IndexType.ALL & ~IndexType.MESSAGE)
            if chunk_index_only
            else IndexType.NONE,
            repeat_channels=chunk_index_only,
            repeat_schemas=chunk_index_only,
            use_statistics=chunk_index_only,
            use_summary_offsets=False,
        )
        w.start()
        with DatasetReader(src) as raw:
            for name, record in raw.metadata.items():
                w.add_metadata(name, dict(record))
        ids: dict[int, int] = {}
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if channel.id not in ids:
                assert schema is not None
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, sid, dict(channel.metadata)
                )
            w.add_message(ids[channel.id], msg.log_time, msg.data, msg.publish_time)
        w.finish()


@pytest.mark.parametrize("chunk_index_only", [False, True])
def test_file_without_summary_is_processed_message_by_message(
    synthetic_raw: tuple[SyntheticSession, Path], tmp_path: Path, chunk_index_only: bool
) -> None:
    s, raw = synthetic_raw
    plain = tmp_path / "nosummary.mcap"
    _copy_without_summary(raw, plain, chunk_index_only=chunk_index_only)
    with DatasetReader(plain) as r:
        # no summary, or a summary without message indexes: no bulk path
        assert r.info.from_summary == chunk_index_only and not r.bulk_readable
    kwargs: dict[str, Any] = {"leap2kinect": s.truth.leap2kinect, "fsync": False}
    process_file(raw, tmp_path / "a.mcap", **kwargs)
    process_file(plain, tmp_path / "b.mcap", **kwargs)
    a, b = _messages(tmp_path / "a.mcap"), _messages(tmp_path / "b.mcap")
    assert a[0] == b[0] and a[3] == b[3]


def test_truncated_bulk_file_is_recoverable(
    synthetic_raw: tuple[SyntheticSession, Path], tmp_path: Path
) -> None:
    s, raw = synthetic_raw
    out = tmp_path / "out.mcap"
    process_file(raw, out, leap2kinect=s.truth.leap2kinect, fsync=False)
    whole = out.read_bytes()
    half = tmp_path / "half.mcap"
    with out.open("rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        last = max(c.chunk_start_offset for c in summary.chunk_indexes)
    half.write_bytes(whole[: last + 100])  # inside the last chunk (/derived/arm_angle)
    recover(half, tmp_path / "fixed.mcap")
    with DatasetReader(tmp_path / "fixed.mcap") as r:
        counts = {t: i.messages for t, i in r.info.topics.items()}
        kinect = r.read_kinect_arrays()
    assert counts[TOPIC_KINECT_FRAMES] == counts["/fused/joints"] == len(s.kinect)
    assert counts.get("/derived/arm_angle", 0) == 0
    np.testing.assert_array_equal(kinect.positions_m, s.kinect.positions_m)


def test_a_failed_bulk_write_leaves_the_previous_output_and_no_partial_file(
    synthetic_raw: tuple[SyntheticSession, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from armcap.datasets import DatasetWriteError, _processed

    s, raw = synthetic_raw
    out = tmp_path / "dataset.mcap"
    kwargs: dict[str, Any] = {"leap2kinect": s.truth.leap2kinect, "fsync": False}
    process_file(raw, out, **kwargs)
    before = out.read_bytes()
    real_write = _processed._write

    def half_then_fail(
        raw_reader: DatasetReader, summary: Summary, stream: IO[bytes], *args: Any
    ) -> NoReturn:
        real_write(raw_reader, summary, stream, *args)
        stream.truncate(stream.tell() // 2)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_processed, "_write", half_then_fail)
    with pytest.raises(DatasetWriteError, match="dataset.mcap: cannot write"):
        process_file(raw, out, **kwargs)
    assert out.read_bytes() == before  # the earlier dataset is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dataset.mcap"]  # no temp file left


@pytest.mark.parametrize(
    ("shift", "match"),
    [
        (1, "points at a non-message record"),  # one byte into the record
        (1 << 40, "points outside its chunk"),
        ("other", "points at another channel"),  # the other topic's message
    ],
)
def test_a_damaged_message_index_is_found_by_the_bulk_read_and_the_chunk_check(
    tmp_path: Path, shift: int | str, match: str
) -> None:
    from armcap.datasets import CorruptDatasetError, validate_dataset
    from mcap.reader import SeekingReader

    path = tmp_path / "two.mcap"
    with DatasetWriter(path, fsync=False) as w:
        for i in range(20):
            w.write(TOPIC_KINECT_FRAMES, KinectFrame(frame_index=i), log_time_ns=i)
            w.write(TOPIC_LEAP_FRAMES, LeapFrame(frame_id=i), log_time_ns=i)
    with path.open("rb") as f:
        summary = SeekingReader(f).get_summary()
    assert summary is not None
    ids = {c.topic: c.id for c in summary.channels.values()}
    (chunk,) = summary.chunk_indexes
    at = chunk.message_index_offsets[ids[TOPIC_KINECT_FRAMES]] + 15  # its first (time, offset)
    data = bytearray(path.read_bytes())
    offset = int.from_bytes(data[at + 8 : at + 16], "little")
    if shift == "other":
        other = chunk.message_index_offsets[ids[TOPIC_LEAP_FRAMES]] + 15
        new = int.from_bytes(data[other + 8 : other + 16], "little")
    else:
        new = offset + int(shift)
    data[at + 8 : at + 16] = new.to_bytes(8, "little")
    path.write_bytes(bytes(data))

    with DatasetReader(path) as reader:
        with pytest.raises(CorruptDatasetError, match=match):
            reader.bulk_payloads([TOPIC_KINECT_FRAMES])
        with pytest.raises(CorruptDatasetError, match=match):
            reader.check_indexes()
        assert reader.bulk_payloads([TOPIC_LEAP_FRAMES])  # the other topic's are fine
    report = validate_dataset(path)
    assert report.corrupt and match in report.issues[-1].message


def test_derived_arrays_in_bulk_equal_message_by_message(
    synthetic_raw: tuple[SyntheticSession, Path], tmp_path: Path
) -> None:
    """The derived topics' wire-byte decoding against protobuf's, on a processed file
    (invalid frames included: the synthetic session's first TCP frames are), and a layout
    it does not take (a message without its flags) read message by message."""
    import dataclasses

    from armcap.datasets import TOPIC_BODY_FRAME, TOPIC_FUSED_JOINTS, TOPIC_TCP
    from armcap.datasets import _derived_arrays as derived

    s, raw = synthetic_raw
    out = tmp_path / "dataset.mcap"
    process_file(raw, out, leap2kinect=s.truth.leap2kinect, fsync=False)
    readers: dict[str, tuple[Callable[..., Any], Callable[..., Any]]] = {
        TOPIC_FUSED_JOINTS: (derived._fused_from_payloads, derived._fused_by_message),
        TOPIC_BODY_FRAME: (derived._body_frame_from_payloads, derived._body_frame_by_message),
        TOPIC_TCP: (derived._tcp_from_payloads, derived._tcp_by_message),
    }
    with DatasetReader(out) as reader:
        for name, (decode, by_message) in readers.items():
            done, a = derived._bulk(reader, name, decode)
            b = by_message(reader)
            assert done, name  # read in bulk, not fallen back
            assert a is not None and b is not None, name
            for field in dataclasses.fields(a):
                x, y = getattr(a, field.name), getattr(b, field.name)
                if isinstance(x, np.ndarray):
                    assert x.dtype == y.dtype and not x.flags.writeable, (name, field.name)
                    np.testing.assert_array_equal(x, y, err_msg=f"{name}.{field.name}")
                else:
                    assert x == y, (name, field.name)
        tcp = derived.read_tcp_arrays(reader)
        assert tcp is not None and 0 < np.count_nonzero(tcp.valid) <= tcp.valid.size
    # one fused message without flags: not the layout 'process' writes
    odd = tmp_path / "odd.mcap"
    with DatasetWriter(odd, fsync=False) as w:
        for i in range(3):
            msg = FusedJoints(
                time_ns=i, positions_m=[0.1 * i] * 75, confidence=[1.0] * 25, frame="kinect"
            )
            if i != 1:
                msg.flags = bytes([i] * 25)
            w.write(TOPIC_FUSED_JOINTS, msg, log_time_ns=i)
        w.write(TOPIC_TCP, Tcp(time_ns=0, valid=False), log_time_ns=0)  # no position at all
        w.write(TOPIC_BODY_FRAME, BodyFrame(time_ns=0, valid=False), log_time_ns=0)
    with DatasetReader(odd) as reader:
        fused = derived.read_fused_arrays(reader)
        assert fused is not None
        np.testing.assert_array_equal(fused.flags[:, 0], [0, 0, 2])
        tcp, body = derived.read_tcp_arrays(reader), derived.read_body_frame_arrays(reader)
        assert tcp is not None and body is not None
        assert np.isnan(tcp.position_m).all() and not tcp.valid.any()
        assert np.isnan(body.body2frame).all()


def test_whole_topic_messages_by_the_indexes_equal_the_record_by_record_ones(
    synthetic_raw: tuple[SyntheticSession, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from armcap.datasets import _bulk_read as bulk
    from armcap.datasets import dataset_info

    s, raw = synthetic_raw
    out = tmp_path / "dataset.mcap"
    process_file(raw, out, leap2kinect=s.truth.leap2kinect, fsync=False)

    def everything(
        reader: DatasetReader, whole: bool = True
    ) -> dict[str, list[tuple[int, int, bytes]]]:
        return {
            topic: [
                (m.log_time_ns, m.publish_time_ns, m.message.SerializeToString())
                for m in (reader.topic_messages(topic) if whole else reader.messages(topic))
            ]
            for topic in reader.topics
        }

    with DatasetReader(out) as reader:
        fast = everything(reader)
        used: list[set[int] | None] = []
        original = bulk.iter_log_time_messages

        def spy(*args: Any) -> Any:
            used.append(args[2])  # the channels asked for
            return original(*args)

        monkeypatch.setattr("armcap.datasets._reader.iter_log_time_messages", spy)
        assert everything(reader) == fast and len(used) == len(reader.topics)  # by the indexes
        assert everything(reader, whole=False) == fast  # the stream
        monkeypatch.setattr(DatasetReader, "bulk_readable", property(lambda self: False))
        used.clear()
        assert everything(reader) == fast and used == []  # record by record (mcap's reader)
    assert sum(len(v) for v in fast.values()) == dataset_info(out).message_count


def test_validate_by_the_indexes_reports_as_record_by_record(
    synthetic_raw: tuple[SyntheticSession, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """validate's one pass over the chunks (the messages and their indexes together) gives
    the report of the mcap reader's record-by-record pass."""
    from armcap.datasets import validate_dataset

    s, raw = synthetic_raw
    out = tmp_path / "dataset.mcap"
    process_file(raw, out, leap2kinect=s.truth.leap2kinect, fsync=False)
    fast = validate_dataset(out)
    monkeypatch.setattr(DatasetReader, "bulk_readable", property(lambda self: False))
    slow = validate_dataset(out)
    assert fast.to_json_dict() == slow.to_json_dict() and fast.ok()


def test_log_time_order_by_the_indexes_is_the_mcap_readers(
    synthetic_raw: tuple[SyntheticSession, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """messages(), trim, split and merge take log-time order from the message indexes;
    it is the mcap reader's exactly (log time, then chunk offset, then position), and so
    is the storage order (validate, log_time_order=False), on
    chunks that overlap in time (a processed file; random stamps in 300-byte chunks,
    with many equal log times) and with topic and time windows."""
    import itertools
    import random

    from armcap.datasets import TOPIC_ARM_ANGLE, TOPIC_TCP, ArmAngle
    from armcap.datasets import _bulk_read as bulk
    from mcap.reader import SeekingReader

    s, raw = synthetic_raw
    processed = tmp_path / "dataset.mcap"
    process_file(raw, processed, leap2kinect=s.truth.leap2kinect, fsync=False)
    ties = tmp_path / "ties.mcap"
    rng = random.Random(0)
    with DatasetWriter(ties, fsync=False, chunk_size_bytes=300) as w:
        for i in range(400):
            t = 1000 + rng.randrange(60)
            if rng.random() < 0.5:
                w.write(TOPIC_TCP, Tcp(time_ns=i, position_m=[i, 0, 0], valid=True), log_time_ns=t)
            else:
                w.write(TOPIC_ARM_ANGLE, ArmAngle(time_ns=i, valid=True), log_time_ns=t)
    calls: list[int] = []
    original = bulk.iter_log_time_messages

    def spy(*args: Any) -> Any:
        calls.append(1)
        return original(*args)

    monkeypatch.setattr("armcap.datasets._reader.iter_log_time_messages", spy)
    for path, topics in ((processed, [TOPIC_TCP, TOPIC_KINECT_FRAMES]), (ties, [TOPIC_TCP])):
        with path.open("rb") as f:
            summary = SeekingReader(f).get_summary()
            assert summary is not None and len(summary.chunk_indexes) > 1
            times = sorted(
                m.log_time for _, _, m in SeekingReader(f).iter_messages(log_time_order=False)
            )
        lo, hi = times[len(times) // 3], times[2 * len(times) // 3]
        cases = ((None, None, None), (topics, lo, hi), (topics, None, lo))
        for (wanted, start, end), order in itertools.product(cases, (True, False)):
            with path.open("rb") as f:
                expected = [
                    (ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
                    for _, ch, m in SeekingReader(f).iter_messages(
                        topics=wanted,
                        starting_at=start,
                        ending_before=end,
                        log_time_order=order,
                    )
                ]
            with DatasetReader(path) as reader:
                got = [
                    (ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
                    for _, ch, m in reader._raw(wanted, start, end, order)
                ]
            assert got == expected and got, (path.name, wanted, start, end, order)
    assert len(calls) == 6  # the indexed merge gave every log-time one
