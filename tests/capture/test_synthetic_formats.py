"""A synthetic session saved in the real formats has the layout of the real files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from armcap.capture import SyntheticSession, generate_session, open_source
from armcap.capture._lzstring import decompress_from_base64
from armcap.configs import SyntheticConfig


@pytest.fixture(scope="module")
def saved(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[SyntheticSession, dict[str, Path], Path]:
    session = generate_session(SyntheticConfig(duration_s=4.0, seed=8))
    folder = tmp_path_factory.mktemp("syn")
    paths = session.save(folder)
    plain = session.save(folder / "plain", compress_leap=False)
    return session, paths, plain["leap"]


def _load_playback(path: Path) -> dict[str, Any]:
    text = path.read_text(encoding="utf-8")
    if not text.lstrip().startswith("{"):
        text = decompress_from_base64(text.strip())
    data: dict[str, Any] = json.loads(text)
    return data


def test_kinect_csv_has_the_real_layout(
    saved: tuple[SyntheticSession, dict[str, Path], Path], data_dir: Path
) -> None:
    _, paths, _ = saved
    real = (data_dir / "kinect-csv" / "joints.csv").read_bytes()
    ours = paths["kinect"].read_bytes()
    for blob in (real, ours):
        assert b"\r" not in blob  # LF, as the real files (the README says CR/LF)
        lines = blob.decode().splitlines()
        for line in lines[:50]:
            fields = line.split(",")
            assert len(fields) == 102 and fields[-1] == ""  # 1 + 25*4 values and a trailing comma
            int(fields[0])  # 100 ns ticks
            assert {f for f in fields[4:101:4]} <= {"0", "1", "2"}


def test_leap_playback_has_the_real_layout(
    saved: tuple[SyntheticSession, dict[str, Path], Path], data_dir: Path
) -> None:
    _, paths, plain = saved
    real = _load_playback(data_dir / "leap-playback" / "waiting-short.json.lz")
    for ours in (_load_playback(paths["leap"]), _load_playback(plain)):
        assert set(ours) == set(real) == {"metadata", "frames"}
        assert set(real["metadata"]) <= set(ours["metadata"])
        assert ours["metadata"]["frames"] == len(ours["frames"])  # a true count, unlike real files
        real_frame = next(f for f in real["frames"] if f.get("hands"))
        our_frame = next(f for f in ours["frames"] if f.get("hands"))
        assert set(real_frame) <= set(our_frame)
        assert set(real_frame["hands"][0]) <= set(our_frame["hands"][0])
        assert set(real_frame["pointables"][0]) <= set(our_frame["pointables"][0])
        assert all("currentFrameRate" in f for f in ours["frames"])
        # positions in mm, time in µs, as the service sends them
        palm_mm = np.array(our_frame["hands"][0]["palmPosition"])
        assert 20 < palm_mm[1] < 600
        gaps_us = np.diff([f["timestamp"] for f in ours["frames"]])
        assert 5000 < np.median(gaps_us) < 15000


def test_saved_files_read_back_through_open_source(
    saved: tuple[SyntheticSession, dict[str, Path], Path],
) -> None:
    session, paths, _ = saved
    with open_source(paths["kinect"]) as src:
        kinect = list(src.frames())
    with open_source(paths["leap"]) as src:
        leap = list(src.frames())
    assert len(kinect) == len(session.kinect) and len(leap) == len(session.leap)
    np.testing.assert_allclose(
        np.stack([f.bodies[0].positions_m for f in kinect]), session.kinect.positions_m, atol=1e-5
    )
    present = [f for f in leap if f.hands]
    assert len(present) == int(session.leap.present.sum())
