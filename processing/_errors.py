"""Errors of the processing stage."""

from __future__ import annotations

from ..configs import ArmcapError

__all__ = ["CalibrationMismatchWarning", "MissingCalibrationError", "ProcessingError"]


class ProcessingError(ArmcapError, ValueError):
    """Processing cannot go on with these inputs (the message says which and why).

    Attributes
    ----------
    stream : str or None
        ``"kinect"`` or ``"leap"`` when one stream is at fault.
    """

    def __init__(self, message: str, *, stream: str | None = None) -> None:
        super().__init__(message)
        self.stream = stream


class MissingCalibrationError(ProcessingError):
    """Both sensors were recorded but no ``leap2kinect`` was given (run ``armcap calibrate``)."""


class CalibrationMismatchWarning(UserWarning):
    """A processed session's sensors do not line up as the calibration says: the Leap's
    hand lies far from the Kinect's (``leap2kinect`` probably does not fit it;
    ``ProcessingConfig.max_leap_kinect_offset_m``), or, without a clock offset, the data
    did not tell the Leap's lag behind the Kinect."""
