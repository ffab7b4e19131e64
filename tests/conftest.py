"""Shared pytest fixtures."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The folder of small test fixtures (copied real files, with PROVENANCE.md)."""
    return DATA


@pytest.fixture(scope="session")
def write_calibration_toml() -> Callable[[Path, np.ndarray], Path]:
    """``write(path, leap2kinect)``: a checkerboard calibration TOML with that transform
    (nominal intrinsics and error figures), as ``armcap calibrate`` writes it."""
    from armcap.calibration import CalibrationResult, CameraIntrinsics, write_calibration

    def intrinsics(name: str) -> CameraIntrinsics:
        k = np.array([[365.0, 0, 256], [0, 365.0, 212], [0, 0, 1]])
        return CameraIntrinsics(name, k, np.zeros(5), (512, 424), 0.2)

    def write(path: Path, leap2kinect: np.ndarray) -> Path:
        result = CalibrationResult(
            np.asarray(leap2kinect, dtype=float), 1.0, 0.1, 0.2, 0.2, 1.0, 1.0, ("v",), (),
            (), (1.0,), (0.1,), (7, 6), 0.04, intrinsics("kinect"), intrinsics("leap"),
        )  # fmt: skip
        write_calibration(result, path)
        return path

    return write


@pytest.fixture(scope="session")
def write_foreign_mcap() -> Callable[..., Path]:
    """``write(path, topic="/x", log_time_ns=1)``: a valid MCAP of another tool (one JSON
    message, no armcap metadata, no protobuf schema)."""
    from mcap.writer import Writer

    def write(path: Path, topic: str = "/x", log_time_ns: int = 1) -> Path:
        with open(path, "wb") as f:
            writer = Writer(f)
            writer.start()
            schema = writer.register_schema("x", "jsonschema", b"{}")
            channel = writer.register_channel(topic, "json", schema)
            writer.add_message(channel, log_time=log_time_ns, data=b"{}", publish_time=log_time_ns)
            writer.finish()
        return path

    return write


@pytest.fixture(scope="session")
def add_json_topic() -> Callable[[Path, Path, str], Path]:
    """``add(src, dst, topic)``: ``src``'s metadata and messages (not its attachments)
    rewritten with the plain mcap library, a JSON message on ``topic`` after every 10th
    message (as another tool adding its notes would)."""

    def add(src: Path, dst: Path, topic: str) -> Path:
        from mcap.reader import make_reader
        from mcap.writer import Writer

        with src.open("rb") as f, dst.open("wb") as g:
            reader, writer = make_reader(f), Writer(g)
            writer.start()
            for record in reader.iter_metadata():
                writer.add_metadata(record.name, dict(record.metadata))
            note = writer.register_channel(
                topic, "json", writer.register_schema("n", "jsonschema", b"{}")
            )
            channels: dict[int, int] = {}
            for i, (schema, channel, message) in enumerate(reader.iter_messages()):
                if channel.id not in channels:
                    assert schema is not None
                    sid = writer.register_schema(schema.name, schema.encoding, schema.data)
                    channels[channel.id] = writer.register_channel(
                        channel.topic, channel.message_encoding, sid, dict(channel.metadata)
                    )
                writer.add_message(
                    channels[channel.id], message.log_time, message.data, message.log_time
                )
                if i % 10 == 0:
                    writer.add_message(note, message.log_time, b'{"note": 1}', message.log_time)
            writer.finish()
        return dst

    return add


def pytest_configure(config: pytest.Config) -> None:
    """Compiled casadi functions (ioc) go to pytest's cache folder, not the user's ~/.cache:
    built once (about 2 s per model variant) and reused across runs of the suite."""
    import os

    cache = getattr(config, "cache", None)  # None with -p no:cacheprovider
    if not os.environ.get("ARMCAP_CACHE_DIR") and cache is not None:
        os.environ["ARMCAP_CACHE_DIR"] = str(cache.mkdir("armcap-casadi"))
