"""The Rerun view of armcap files: sessions, datasets and IOC fits, saved, spawned or served.

:func:`log_view` logs files into a :class:`rerun.RecordingStream` (whole topics with
``send_columns``); :func:`save_view` writes an ``.rrd`` with the default blueprint;
:func:`serve_command` / :func:`serve_rrd` run the Rerun web viewer on a loopback address
unless another one is asked for explicitly (:func:`check_bind`).
"""

from __future__ import annotations

import contextlib
import hashlib
import ipaddress
import os
import signal
import subprocess
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy.typing as npt
import rerun as rr
import rerun.blueprint as rrb

from ..configs import ViewConfig
from ._atomic import atomic_path
from ._view_blueprint import default_blueprint
from ._view_data import SessionView, read_session_view
from ._view_errors import ViewError
from ._view_ioc import ioc_fit_from_csv, read_ioc_fit
from ._view_log import (
    log_arm_angle,
    log_body_frame,
    log_fused,
    log_kinect,
    log_leap,
    log_segments,
    log_static_scene,
    log_tcp,
)
from ._view_log_ioc import log_ioc_fit
from ._view_style import ENTITY_SERIES

__all__ = [
    "APPLICATION_ID",
    "ViewContents",
    "check_bind",
    "is_loopback",
    "log_session",
    "log_view",
    "new_recording",
    "recording_id_of",
    "save_view",
    "serve_command",
    "serve_rrd",
    "stop_server",
]

#: Rerun application id of every armcap recording.
APPLICATION_ID = "armcap"
_DEFAULT_CONFIG = ViewConfig()


@dataclass(slots=True)
class ViewContents:
    """What was logged, so the blueprint shows exactly that.

    Attributes
    ----------
    series : list of str
        Series entity paths.
    has_world, has_segments, has_events : bool
    ioc_roots : list of str
        Entity paths of IOC fits.
    """

    series: list[str] = field(default_factory=list)
    has_world: bool = False
    has_segments: bool = False
    has_events: bool = False
    ioc_roots: list[str] = field(default_factory=list)

    def blueprint(self) -> rrb.Blueprint:
        """The default blueprint for these contents."""
        return default_blueprint(
            series=self.series,
            has_world=self.has_world,
            has_segments=self.has_segments,
            has_events=self.has_events,
            ioc_roots=self.ioc_roots,
        )


def recording_id_of(paths: Sequence[str | Path]) -> str:
    """A recording id that is the same for the same files and differs between files.

    Rerun merges recordings that share an id, so two sessions both called ``raw.mcap``
    must not get the same one; the id hashes the resolved paths and sizes.
    """
    digest = hashlib.sha1()
    for p in paths:
        path = Path(p).resolve()
        digest.update(str(path).encode())
        digest.update(str(path.stat().st_size if path.exists() else -1).encode())
    return f"armcap-{Path(paths[0]).stem}-{digest.hexdigest()[:12]}"


def new_recording(name: str, *, recording_id: str | None = None) -> rr.RecordingStream:
    """A recording stream of application ``armcap`` (not the global one)."""
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or f"armcap-{name}")
    rec.send_recording_name(name)
    return rec


def _arm_joints(names: Sequence[str], arm: str) -> tuple[str, ...]:
    if arm != "left":
        return tuple(names)
    return tuple(
        n.replace("Right", "\0").replace("Left", "Right").replace("\0", "Left") for n in names
    )


def log_session(
    rec: rr.RecordingStream, view: SessionView, *, config: ViewConfig = _DEFAULT_CONFIG
) -> ViewContents:
    """Log every topic of a session view (absent ones are skipped).

    Parameters
    ----------
    rec : rerun.RecordingStream
    view : SessionView
        From :func:`read_session_view`.
    config : ViewConfig

    Returns
    -------
    ViewContents
    """
    contents = ViewContents(has_world=True)
    start = view.start_ns
    log_static_scene(
        rec,
        leap2kinect=view.leap2kinect,
        axis_length_m=config.axis_length_m,
        with_leap=view.leap is not None,
        start_ns=start,
    )
    if view.leap is not None and view.leap2kinect is None:
        contents.has_events = True
    if view.kinect is not None:
        log_kinect(
            rec,
            view.kinect,
            start_ns=start,
            joint_names=view.joint_names,
            radius_m=config.kinect_radius_m,
        )
        contents.series += [
            f"{ENTITY_SERIES}/kinect/tracked_joints",
            f"{ENTITY_SERIES}/kinect/inferred_joints",
        ]
    if view.leap is not None:
        log_leap(rec, view.leap, start_ns=start, radius_m=config.leap_radius_m)
        contents.series.append(f"{ENTITY_SERIES}/leap/confidence")
    if view.fused is not None:
        weights = _arm_joints(config.arm_series_joints, view.session.get("arm", "right"))
        log_fused(
            rec,
            view.fused,
            start_ns=start,
            joint_names=view.joint_names,
            weight_joints=weights,
            radius_m=1.3 * config.kinect_radius_m,
        )
        contents.series += [f"{ENTITY_SERIES}/fusion_weights/{n}" for n in weights]
    if view.body_frame is not None:
        log_body_frame(rec, view.body_frame, start_ns=start, axis_length_m=config.axis_length_m)
    if view.tcp is not None:
        log_tcp(
            rec,
            view.tcp,
            start_ns=start,
            axis_length_m=0.6 * config.axis_length_m,
            trail_s=config.tcp_trail_s,
            trail_steps=config.trail_fade_steps,
        )
        contents.series.append(f"{ENTITY_SERIES}/tcp_speed")
    if view.arm_angle is not None:
        log_arm_angle(rec, view.arm_angle, start_ns=start)
        contents.series.append(f"{ENTITY_SERIES}/arm_angle")
    if view.segments is not None and view.segments.index.shape[0] > 0:
        log_segments(rec, view.segments, start_ns=start)
        contents.has_segments = contents.has_events = True
    return contents


def log_view(
    rec: rr.RecordingStream,
    paths: Iterable[str | Path],
    *,
    config: ViewConfig = _DEFAULT_CONFIG,
    leap2kinect: npt.ArrayLike | None = None,
    reference: str | Path | None = None,
) -> ViewContents:
    """Log armcap files into ``rec``: sessions, datasets and IOC fits.

    ``.mcap``: a session or dataset (at most one per recording: they would share the
    ``world`` entities). ``.npz``: an IOC fit file (:func:`write_ioc_fit`). ``.csv``: a
    model trajectory (``armcap ioc generate``), shown against ``reference`` (a trajectory
    CSV too). Each fit goes under ``ioc/<file stem>``.

    Raises
    ------
    ViewError
        Two sessions, a fit file that is not one, or a ``.csv`` without ``reference``.
    DatasetError
        An MCAP file that cannot be read or has nothing to view.
    """
    contents = ViewContents()
    for raw in paths:
        path = Path(raw)
        suffix = path.suffix.lower()
        if suffix in (".npz", ".csv"):
            if suffix == ".npz":
                fit = read_ioc_fit(path)
            elif reference is None:
                raise ViewError(
                    f"{path}: a model trajectory CSV is shown against a reference: "
                    "give --reference REF.csv",
                    path=str(path),
                )
            else:
                fit = ioc_fit_from_csv(path, reference)
            contents.ioc_roots.append(
                log_ioc_fit(rec, fit, name=path.stem, axis_length_m=config.axis_length_m)
            )
            continue
        if contents.has_world:
            raise ViewError(
                f"{path}: one session per view (a session is already logged); "
                "view the other file separately",
                path=str(path),
            )
        view = read_session_view(path, leap2kinect=leap2kinect)
        rec.send_recording_start_time_nanos(view.start_ns)
        got = log_session(rec, view, config=config)
        got.ioc_roots = contents.ioc_roots
        contents = got
    return contents


def save_view(
    paths: Sequence[str | Path],
    out: str | Path,
    *,
    config: ViewConfig = _DEFAULT_CONFIG,
    leap2kinect: npt.ArrayLike | None = None,
    reference: str | Path | None = None,
) -> tuple[Path, ViewContents]:
    """Write the view of ``paths`` to the ``.rrd`` file ``out`` with its default blueprint.

    Parameters are those of :func:`log_view`.

    Returns
    -------
    out : Path
    contents : ViewContents
    """
    if not paths:
        raise ViewError("nothing to view: no files given")
    out = Path(out)
    rec = new_recording(Path(paths[0]).stem, recording_id=recording_id_of(paths))
    try:
        # Log first, then save: the blueprint depends on what was found, and the stream
        # buffers everything until its sink is set. Saved beside ``out`` and renamed onto
        # it when whole (a missing folder is created).
        contents = log_view(rec, paths, config=config, leap2kinect=leap2kinect, reference=reference)
        with atomic_path(out, suffix=".rrd") as tmp:
            try:
                rec.save(tmp, default_blueprint=contents.blueprint())
                rec.flush()
                rec.disconnect()  # writes the footer; a reader needs it
            except RuntimeError as exc:  # rerun's own I/O errors
                raise ViewError(f"{out}: cannot write the view: {exc}", path=str(out)) from exc
    finally:
        rec.disconnect()
    return out, contents


def is_loopback(address: str) -> bool:
    """Whether ``address`` (IP or ``localhost``) only accepts local connections."""
    if address == "localhost":
        return True
    try:
        return ipaddress.ip_address(address).is_loopback
    except ValueError:
        return False


def check_bind(config_bind: str, cli_bind: str | None) -> str:
    """The address to serve on: loopback unless a non-loopback one is given explicitly.

    Parameters
    ----------
    config_bind : str
        ``[view] bind`` of the configuration.
    cli_bind : str or None
        ``--bind`` as given on the command line (None when absent).

    Raises
    ------
    ViewError
        The configuration names a non-loopback address and ``--bind`` was not given,
        or ``--bind`` is not an IP address.
    """
    if cli_bind is not None:
        try:
            ipaddress.ip_address(cli_bind)
        except ValueError:
            if cli_bind != "localhost":
                raise ViewError(f"--bind: expected an IP address, got {cli_bind!r}") from None
        return cli_bind
    if not is_loopback(config_bind):
        raise ViewError(
            f"refusing to serve on non-loopback address {config_bind} from the configuration "
            f"([view] bind): the viewer would be reachable from other machines; pass "
            f"--bind {config_bind} to mean it"
        )
    return config_bind


def _rerun_executable() -> list[str]:
    """The Rerun CLI binary itself (not the ``python -m rerun`` wrapper, whose child
    would outlive a terminated wrapper)."""
    override = os.environ.get("RERUN_CLI_PATH")
    if override:
        return [override]
    try:
        import rerun_cli
    except ImportError:  # pragma: no cover - rerun-sdk always ships it
        return [sys.executable, "-m", "rerun"]
    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "rerun"]


def serve_command(rrd: str | Path | None, *, bind: str, grpc_port: int, web_port: int) -> list[str]:
    """The ``rerun`` command line serving ``rrd`` (or a live proxy if None) on ``bind``.

    Serving goes through the Rerun CLI because its ``--bind`` covers both the gRPC proxy
    and the web viewer, whereas the SDK's ``serve_grpc`` listens on every interface.
    """
    cmd = [
        *_rerun_executable(),
        "--serve-web",
        "--bind",
        bind,
        "--port",
        str(grpc_port),
        "--web-viewer-port",
        str(web_port),
    ]
    if rrd is not None:
        cmd.append(str(rrd))
    return cmd


def serve_rrd(
    rrd: str | Path | None, *, bind: str, grpc_port: int, web_port: int
) -> subprocess.Popen[bytes]:
    """Start the Rerun web viewer serving ``rrd`` on ``bind`` (returns the process).

    The viewer is at ``http://{bind}:{web_port}``. The process runs in its own session;
    stop it with :func:`stop_server`.
    """
    return subprocess.Popen(
        serve_command(rrd, bind=bind, grpc_port=grpc_port, web_port=web_port),
        stdin=subprocess.DEVNULL,
        start_new_session=sys.platform != "win32",
    )


def stop_server(process: subprocess.Popen[bytes], *, timeout_s: float = 5.0) -> None:
    """Terminate a server from :func:`serve_rrd` and anything it started, and reap it."""
    if process.poll() is None:
        if sys.platform != "win32":
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGTERM)
        else:  # pragma: no cover
            process.terminate()
    try:
        process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        if sys.platform != "win32":
            os.killpg(process.pid, signal.SIGKILL)
        else:  # pragma: no cover
            process.kill()
        process.wait()
