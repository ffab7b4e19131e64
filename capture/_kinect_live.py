"""The plug-in point for live Kinect v2 capture (Kinect for Windows SDK 2.0, Windows only).

armcap does not capture from a Kinect v2 itself: the sensor is driven only by Microsoft's
Kinect for Windows SDK 2.0 runtime, which exists for Windows 8/10 on x64 with USB 3.0, and
these machines (Linux) do not have it. What armcap defines is the contract a binding
must meet, so that a binding written on a Windows machine (for example over ``pykinect2``,
the Python wrapper of the SDK's COM interfaces) plugs into ``armcap capture`` and every
later stage unchanged.

A binding is any object that satisfies :class:`KinectLiveSource`:

- ``device = "kinect"`` and a ``name`` (e.g. ``"kinect-v2:live"``);
- ``frames(*, start_ns=None, end_ns=None)`` yields one :class:`KinectFrame` per
  ``BodyFrame`` the SDK delivers, in arrival order, with

  - ``device_time_ns = RelativeTime * 100``: the SDK's ``IBodyFrame::get_RelativeTime``
    is a ``TIMESPAN`` in 100 ns ticks (pykinect2: the ``RelativeTime`` property of the
    acquired ``IBodyFrame``; ``PyKinectRuntime._last_body_frame_time`` is a host clock,
    not the device time);
  - ``host_time_ns = host_time_ns()`` read as soon as the frame is acquired
    (:func:`armcap.capture.host_time_ns`, the clock the Leap client uses too, so the two
    sensors share a host time base);
  - ``frame_index`` counting delivered frames from 0;
  - ``bodies``: one :class:`KinectBody` per body with ``IsTracked``, with
    ``body_id = TrackingId``, ``positions_m`` from ``Joints[j].Position`` (camera space,
    metres, JointType order), ``tracking_state`` from ``Joints[j].TrackingState``
    (NotTracked joints become NaN), and optionally ``orientations_wxyz`` from
    ``JointOrientations[j].Orientation`` reordered (x, y, z, w) → (w, x, y, z), the SDK's
    all-zero quaternion as NaN;

- the acquisition must not block on the consumer: poll ``AcquireLatestFrame`` on its own
  thread into a bounded queue that drops the oldest frame and counts it, as
  :class:`LeapWebSocketSource` does;
- ``close()`` releases the sensor; a context manager is recommended.

Register a binding with :func:`register_kinect_live` (e.g. from a small plug-in module
imported by your own script); :func:`open_kinect_live` then returns it instead of raising.
"""

from __future__ import annotations

import platform
from collections.abc import Callable, Iterator
from typing import Protocol, SupportsInt, runtime_checkable

from ..configs import ArmcapError
from ._frame import KinectFrame

__all__ = [
    "KinectLiveNotAvailableError",
    "KinectLiveSource",
    "kinect_relative_time_ns",
    "open_kinect_live",
    "register_kinect_live",
]

_factory: Callable[[], KinectLiveSource] | None = None


class KinectLiveNotAvailableError(ArmcapError, NotImplementedError):
    """Live Kinect v2 capture is not available on this machine.

    Attributes
    ----------
    system : str
        ``platform.system()`` of this machine.
    """

    def __init__(self, message: str, *, system: str) -> None:
        super().__init__(message)
        self.system = system


@runtime_checkable
class KinectLiveSource(Protocol):
    """What a live Kinect v2 binding implements (a :class:`FrameSource` of ``"kinect"``).

    Attributes
    ----------
    device : str
        ``"kinect"``.
    name : str
        Human-readable origin, e.g. ``"kinect-v2:live"``.

    Notes
    -----
    See the module documentation for the field-by-field mapping from the SDK's
    ``IBody`` to :class:`KinectFrame`; :func:`kinect_relative_time_ns` converts the
    ``RelativeTime`` ticks.
    """

    device: str
    name: str

    def frames(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[KinectFrame]:
        """Yield live body frames in arrival order until :meth:`close`."""
        ...

    def close(self) -> None:
        """Stop acquisition and release the sensor."""
        ...


def kinect_relative_time_ns(relative_time_ticks: SupportsInt) -> int:
    """The SDK's ``RelativeTime`` (a ``TIMESPAN`` of 100 ns ticks) in nanoseconds.

    Examples
    --------
    >>> kinect_relative_time_ns(333_667)
    33366700
    """
    return int(relative_time_ticks) * 100


def register_kinect_live(factory: Callable[[], KinectLiveSource] | None) -> None:
    """Install (or with None, remove) the factory :func:`open_kinect_live` calls.

    Parameters
    ----------
    factory : callable returning KinectLiveSource, or None
        Called with no arguments each time a live Kinect source is opened.
    """
    global _factory
    _factory = factory


def open_kinect_live() -> KinectLiveSource:
    """Open the live Kinect v2 through the registered binding.

    Returns
    -------
    KinectLiveSource
        What the factory given to :func:`register_kinect_live` returned.

    Raises
    ------
    KinectLiveNotAvailableError
        If no binding is registered: armcap ships none, because the Kinect for Windows
        SDK 2.0 is Windows-only. The message says how to plug one in and what works
        instead (recorded Kinect files, the synthetic world).
    ArmcapError
        If the registered factory returns something that is not a ``"kinect"`` source.
    """
    system = platform.system() or "unknown"
    if _factory is None:
        raise KinectLiveNotAvailableError(
            "live Kinect v2 capture needs the Kinect for Windows SDK 2.0, which is "
            f"Windows-only and not available here ({system}); armcap ships no live "
            "Kinect binding. Record with a file source (--kinect FILE: KinectReader CSV, "
            "NTU .skeleton, Azure Kinect JSON) or --kinect synthetic, or on Windows "
            "implement armcap.capture.KinectLiveSource (e.g. over pykinect2) and install "
            "it with armcap.capture.register_kinect_live(factory)",
            system=system,
        )
    source = _factory()
    if not isinstance(source, KinectLiveSource) or source.device != "kinect":
        raise ArmcapError(
            f"the registered Kinect live factory returned {type(source).__name__!r}, "
            "which is not a KinectLiveSource with device 'kinect'"
        )
    return source
