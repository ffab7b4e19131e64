"""The live Kinect v2 plug-in point: a clear error here, and a registered binding works."""

from __future__ import annotations

from collections.abc import Iterator
from typing import cast

import numpy as np
import pytest
from armcap.capture import (
    FrameSource,
    KinectBody,
    KinectFrame,
    KinectLiveNotAvailableError,
    KinectLiveSource,
    host_time_ns,
    kinect_relative_time_ns,
    open_kinect_live,
    register_kinect_live,
)
from armcap.configs import ArmcapError


class _RecordedBinding:
    """What a pykinect2 binding would look like, fed from fixed SDK-like values."""

    device = "kinect"
    name = "kinect-v2:test"

    def __init__(self) -> None:
        self.closed = False

    def frames(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[KinectFrame]:
        for i, ticks in enumerate((1_000_000, 1_333_333, 1_666_667)):
            body = KinectBody(
                body_id=72057594037929000,
                positions_m=np.full((25, 3), 0.5),
                tracking_state=np.full(25, 2, dtype=np.uint8),
            )
            yield KinectFrame(
                device_time_ns=kinect_relative_time_ns(ticks),
                host_time_ns=host_time_ns(),
                frame_index=i,
                bodies=(body,),
            )

    def close(self) -> None:
        self.closed = True


@pytest.fixture(autouse=True)
def _no_binding() -> Iterator[None]:
    register_kinect_live(None)
    yield
    register_kinect_live(None)


def test_open_kinect_live_says_the_sdk_is_windows_only() -> None:
    with pytest.raises(KinectLiveNotAvailableError, match="Windows-only") as info:
        open_kinect_live()
    assert isinstance(info.value, ArmcapError)
    assert isinstance(info.value, NotImplementedError)
    message = str(info.value)
    assert "register_kinect_live" in message and "KinectLiveSource" in message
    assert "--kinect synthetic" in message
    assert isinstance(info.value, KinectLiveNotAvailableError)
    assert info.value.system  # names the platform it ran on


def test_a_registered_binding_is_returned_and_is_a_frame_source() -> None:
    register_kinect_live(_RecordedBinding)
    source = open_kinect_live()
    assert isinstance(source, KinectLiveSource)
    assert isinstance(source, FrameSource)
    frames = list(source.frames())
    assert [f.device_time_ns for f in frames] == [100_000_000, 133_333_300, 166_666_700]
    host = cast("list[int]", [f.host_time_ns for f in frames])  # stamped by host_time_ns()
    assert host == sorted(host)
    source.close()
    assert isinstance(source, _RecordedBinding)
    assert source.closed


def test_a_binding_of_the_wrong_device_is_refused() -> None:
    class _Leapish(_RecordedBinding):
        device = "leap"

    register_kinect_live(_Leapish)
    with pytest.raises(ArmcapError, match="device 'kinect'"):
        open_kinect_live()


def test_relative_time_ticks_are_100_ns() -> None:
    assert kinect_relative_time_ns(0) == 0
    assert kinect_relative_time_ns(333_667) == 33_366_700
    assert isinstance(kinect_relative_time_ns(np.int64(5)), int)
