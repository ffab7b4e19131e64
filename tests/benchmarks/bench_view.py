"""Time of ``armcap view`` on a long synthetic session: reading the MCAP, logging to Rerun.

Run: ``python tests/benchmarks/bench_view.py [--minutes 10] [--processed]``.
Writes a synthetic session (raw Kinect + Leap topics; with ``--processed`` also fused
joints, body frame, TCP, arm angle and segments taken from the ground truth) to a temp
folder, then prints in seconds:

- read: :func:`read_session_view` (MCAP -> arrays);
- log+save: :func:`log_session` with ``send_columns`` and the ``.rrd`` written;

as wall time and CPU time (the CPU time is what counts on a shared, loaded machine);
- the ``.rrd`` size and the rows logged. Not collected by pytest.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from armcap.capture import (
    KINECT_JOINT_NAMES,
    KinectFrame,
    LeapFrame,
    frame_to_message,
    generate_session,
)
from armcap.configs import SyntheticConfig
from armcap.datasets import (
    TOPIC_ARM_ANGLE,
    TOPIC_BODY_FRAME,
    TOPIC_FUSED_JOINTS,
    TOPIC_SEGMENTS,
    TOPIC_TCP,
    ArmAngle,
    BodyFrame,
    DatasetWriter,
    FusedJoints,
    Segment,
    Tcp,
    read_session_view,
    session_metadata,
)
from armcap.datasets._view import log_session, new_recording


def _host_time_ns(frame: KinectFrame | LeapFrame) -> int:
    """Arrival time of a synthetic frame (every one has it), ns."""
    assert frame.host_time_ns is not None
    return frame.host_time_ns


def write_session(path: Path, minutes: float, *, processed: bool) -> tuple[int, int]:
    session = generate_session(SyntheticConfig(duration_s=60.0 * minutes, seed=0))
    kinect = list(session.kinect_source().frames())
    leap = list(session.leap_source().frames())
    meta = session_metadata(subject="bench", joint_names=KINECT_JOINT_NAMES)
    with DatasetWriter(path, metadata=meta, fsync=False, queue_size=1 << 16) as w:
        frames: list[KinectFrame | LeapFrame] = kinect + leap
        for frame in sorted(frames, key=_host_time_ns):
            w.write(*frame_to_message(frame), log_time_ns=_host_time_ns(frame))
        if processed:
            truth = session.truth
            kt = truth.kinect_truth()
            body2kinect = np.linalg.inv(truth.kinect2world) @ kt["body2world"]
            for i, frame in enumerate(kinect):
                t = int(_host_time_ns(frame))
                w.write(
                    TOPIC_FUSED_JOINTS,
                    FusedJoints(
                        time_ns=t,
                        positions_m=kt["joints_m"][i].ravel().tolist(),
                        confidence=[1.0] * 25,
                        flags=bytes(25),
                        frame="kinect",
                    ),
                    log_time_ns=t,
                )
                w.write(
                    TOPIC_BODY_FRAME,
                    BodyFrame(time_ns=t, body2frame=body2kinect[i].ravel().tolist(), valid=True),
                    log_time_ns=t,
                )
                w.write(
                    TOPIC_TCP,
                    Tcp(
                        time_ns=t,
                        position_m=kt["tcp2body"][i, :3, 3].tolist(),
                        quat_wxyz=kt["tcp_quat_wxyz"][i].tolist(),
                        valid=True,
                    ),
                    log_time_ns=t,
                )
                w.write(
                    TOPIC_ARM_ANGLE,
                    ArmAngle(time_ns=t, arm_angle_rad=float(kt["arm_angle_rad"][i]), valid=True),
                    log_time_ns=t,
                )
            for k, (s, e) in enumerate(truth.host_ns_from_true_s(truth.segments_s).tolist()):
                w.write(
                    TOPIC_SEGMENTS,
                    Segment(index=k, start_ns=int(s), end_ns=int(e)),
                    log_time_ns=int(s),
                )
    return len(kinect), len(leap)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--processed", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        mcap = Path(tmp) / "session.mcap"
        t0 = time.perf_counter()
        n_k, n_l = write_session(mcap, args.minutes, processed=args.processed)
        t_write = time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        view = read_session_view(mcap)
        t_read, c_read = time.perf_counter() - t0, time.process_time() - c0
        t0, c0 = time.perf_counter(), time.process_time()
        rec = new_recording("bench")
        contents = log_session(rec, view)
        rrd = Path(tmp) / "session.rrd"
        rec.save(rrd, default_blueprint=contents.blueprint())
        rec.flush()
        rec.disconnect()
        t_log, c_log = time.perf_counter() - t0, time.process_time() - c0
        print(
            f"{args.minutes:g} min session ({'processed' if args.processed else 'raw'}): "
            f"{n_k} Kinect + {n_l} Leap frames, MCAP {mcap.stat().st_size / 1e6:.1f} MB "
            f"(written in {t_write:.1f} s)"
        )
        print("                               wall s   CPU s (this process; rerun's threads too)")
        print(f"  read (MCAP -> arrays)        {t_read:6.2f}  {c_read:6.2f}")
        print(f"  log + save (send_columns)    {t_log:6.2f}  {c_log:6.2f}")
        print(f"  .rrd                         {rrd.stat().st_size / 1e6:6.1f} MB")
        print(f"  series                       {len(contents.series)}")


if __name__ == "__main__":
    main()
