"""Live Leap Motion frames from the service's WebSocket JSON protocol.

The Leap service (SDK 2.x, and Ultraleap's WebSocket bridge) serves tracking frames as
JSON text messages on ``ws://127.0.0.1:6437/v6.json``. The conversation, as leapjs
``lib/connection/base.js``, ``node.js`` and ``lib/protocol.js`` hold it:

1. the service greets with ``{"serviceVersion": "2.3.1+33747", "version": 6}``;
2. the client answers ``{"enableGestures": false}``, ``{"background": true}`` (frames
   also while another application has the focus) and ``{"focused": true}`` (what
   leapjs sends from node);
3. the service then sends one frame object per tracking frame, interleaved with
   ``{"event": {"type": "deviceEvent", "state": {...}}}`` messages.

:class:`LeapWebSocketSource` runs that conversation on a background thread, stamps each
message on arrival with :func:`host_time_ns`, parses it with :func:`parse_leap_frame` and
puts the frame into a bounded queue, so a slow consumer never stalls the socket and the
socket never stalls the consumer. When the service goes away the thread reconnects with
exponential backoff until :meth:`LeapWebSocketSource.close`.
"""

from __future__ import annotations

import ipaddress
import json
import logging
import threading
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from types import TracebackType
from typing import Any
from urllib.parse import urlsplit

from ..configs import CaptureConfig, ConfigError, RecordingFormatError
from ._frame import LeapFrame
from ._host_clock import host_time_ns
from ._leap_json import is_leap_tracking_frame, parse_leap_frame

__all__ = ["DEFAULT_LEAP_URL", "LeapLiveStats", "LeapWebSocketSource", "check_leap_url"]

logger = logging.getLogger(__name__)

#: Where the Leap service listens (protocol v6, loopback only).
DEFAULT_LEAP_URL = "ws://127.0.0.1:6437/v6.json"
#: How often the receiving thread checks for :meth:`LeapWebSocketSource.close`, s.
_POLL_S = 0.05
#: Malformed messages logged at WARNING before the log goes quiet (all are counted).
_MALFORMED_LOGGED = 10


def check_leap_url(url: str, *, allow_remote: bool = False) -> str:
    """Check a Leap service address: ``ws://`` or ``wss://``, loopback unless allowed.

    Parameters
    ----------
    url : str
        For example ``"ws://127.0.0.1:6437/v6.json"``.
    allow_remote : bool
        Accept a host that is not loopback (``127.0.0.0/8``, ``::1``, ``localhost``).
        The Leap service only listens on loopback; a remote address is a bridge the user
        set up on purpose.

    Returns
    -------
    str
        ``url`` unchanged.

    Raises
    ------
    ConfigError
        If the scheme is not ``ws``/``wss``, the host is missing, or the host is not
        loopback and ``allow_remote`` is false.

    Examples
    --------
    >>> check_leap_url("ws://localhost:6437/v6.json")
    'ws://localhost:6437/v6.json'
    """
    parts = urlsplit(url)
    if parts.scheme not in ("ws", "wss"):
        raise ConfigError(
            f"Leap service address {url!r}: expected a ws:// URL, found scheme {parts.scheme!r}",
            key="capture.leap_url",
        )
    host = parts.hostname
    if not host:
        raise ConfigError(f"Leap service address {url!r} has no host", key="capture.leap_url")
    if allow_remote or host == "localhost":
        return url
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False
    if not loopback:
        raise ConfigError(
            f"Leap service address {url!r}: host {host!r} is not loopback; the Leap service "
            "only listens on 127.0.0.1 (for a bridge you set up: allow_remote=True, or "
            "'armcap capture --leap-allow-remote')",
            key="capture.leap_url",
        )
    return url


@dataclass(frozen=True, slots=True)
class LeapLiveStats:
    """A snapshot of a :class:`LeapWebSocketSource`'s counters.

    Attributes
    ----------
    connected : bool
        A WebSocket connection to the service is open now.
    frames_received : int
        Tracking frames parsed and queued since the source started.
    dropped : int
        Frames discarded because the queue was full (the oldest go first).
    malformed : int
        Messages that were neither a frame, an event nor a greeting, or failed to parse.
    events : int
        ``{"event": ...}`` messages (device attached/streaming, ...).
    connections : int
        Successful connections, the first included.
    reconnects : int
        Successful connections after the first.
    failed_attempts : int
        Connection attempts that failed (service absent, refused, handshake error).
    last_error : str or None
        The most recent connection or parse problem, for the status line.
    service_version : str or None
        ``serviceVersion`` from the service's greeting.
    protocol_version : int or None
        ``version`` from the greeting.
    """

    connected: bool
    frames_received: int
    dropped: int
    malformed: int
    events: int
    connections: int
    reconnects: int
    failed_attempts: int
    last_error: str | None
    service_version: str | None
    protocol_version: int | None


class LeapWebSocketSource:
    """A :class:`FrameSource` of live Leap frames from the service's WebSocket.

    Parameters
    ----------
    url : str
        The service's address; loopback unless ``allow_remote``.
    reconnect_initial_s : float
        Wait after the first failed attempt or a lost connection, s. Each further
        failure doubles it, up to ``reconnect_max_s``; a connection that delivers a frame
        resets it.
    reconnect_max_s : float
        Longest wait between attempts, s.
    queue_size : int
        Frames buffered between the receiving thread and :meth:`frames`. When full, the
        oldest frame is dropped and counted in :attr:`dropped`.
    open_timeout_s : float
        Limit on the TCP + WebSocket opening handshake, s.
    background : bool
        Ask for frames while another application has the focus (``{"background": true}``).
    focused : bool
        Tell the service this client has the focus (``{"focused": true}``), as leapjs
        does under node.
    allow_remote : bool
        Accept a host that is not loopback.
    clock : callable returning int
        Arrival clock, ns; default :func:`host_time_ns` (monotonic, on the wall-clock
        scale).

    Attributes
    ----------
    device : str
        ``"leap"``.
    name : str
        The URL.

    Notes
    -----
    The receiving thread starts on :meth:`start`, on entering the context manager, or at
    the first :meth:`frames`/:meth:`poll`. :meth:`close` stops and joins it. Frames carry
    ``host_time_ns`` taken right after the message arrived, before parsing.
    ``device_time_ns`` is the service's clock, which restarts when the service restarts:
    after a reconnect it may jump backwards.

    Examples
    --------
    >>> with LeapWebSocketSource() as leap:  # doctest: +SKIP
    ...     for frame in leap.frames():
    ...         print(frame.frame_id, len(frame.hands), leap.stats().dropped)
    """

    device = "leap"

    def __init__(
        self,
        url: str = DEFAULT_LEAP_URL,
        *,
        reconnect_initial_s: float = 0.25,
        reconnect_max_s: float = 5.0,
        queue_size: int = 1024,
        open_timeout_s: float = 2.0,
        background: bool = True,
        focused: bool = True,
        allow_remote: bool = False,
        clock: Callable[[], int] = host_time_ns,
    ) -> None:
        self.name = check_leap_url(url, allow_remote=allow_remote)
        if not reconnect_initial_s > 0:
            raise ConfigError(
                f"reconnect_initial_s: expected > 0, got {reconnect_initial_s}",
                key="capture.reconnect_initial_s",
            )
        if not reconnect_max_s >= reconnect_initial_s:
            raise ConfigError(
                f"reconnect_max_s: expected >= reconnect_initial_s ({reconnect_initial_s}), "
                f"got {reconnect_max_s}",
                key="capture.reconnect_max_s",
            )
        if queue_size < 1:
            raise ConfigError(
                f"queue_size: expected >= 1, got {queue_size}", key="capture.leap_queue_size"
            )
        self.url = url
        self.reconnect_initial_s = float(reconnect_initial_s)
        self.reconnect_max_s = float(reconnect_max_s)
        self.queue_size = int(queue_size)
        self.open_timeout_s = float(open_timeout_s)
        self._hello: tuple[dict[str, bool], ...] = (
            {"enableGestures": False},
            *(({"background": True},) if background else ()),
            *(({"focused": True},) if focused else ()),
        )
        self._clock = clock
        self._queue: deque[LeapFrame] = deque()
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        # Counters: written by the receiving thread under self._cond, read by stats().
        self._connected = False
        self._received = 0
        self._dropped = 0
        self._malformed = 0
        self._events = 0
        self._connections = 0
        self._failed_attempts = 0
        self._last_error: str | None = None
        self._service_version: str | None = None
        self._protocol_version: int | None = None
        #: Messages received on the current connection, the greeting being message 1.
        self._messages = 0

    @classmethod
    def from_config(cls, config: CaptureConfig, url: str | None = None) -> LeapWebSocketSource:
        """A source with the reconnect and queue settings of a :class:`CaptureConfig`.

        Parameters
        ----------
        config : CaptureConfig
        url : str, optional
            Overrides ``config.leap_url`` (e.g. from ``--leap ws://...``).
        """
        return cls(
            url if url is not None else config.leap_url,
            reconnect_initial_s=config.reconnect_initial_s,
            reconnect_max_s=config.reconnect_max_s,
            queue_size=config.leap_queue_size,
        )

    # -- lifecycle -------------------------------------------------------------------

    def start(self) -> LeapWebSocketSource:
        """Start the receiving thread (idempotent); returns ``self``.

        Raises
        ------
        ConfigError
            If the source was closed (a closed source cannot be restarted).
        """
        if self._closed:
            raise ConfigError(f"{self.name}: this LeapWebSocketSource is closed")
        if self._thread is None:
            self._thread = threading.Thread(
                target=self._run, name=f"armcap-leap-live {self.name}", daemon=True
            )
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop receiving, close the connection and join the thread (idempotent).

        Frames still in the queue remain readable through :meth:`frames`, which ends
        once the queue is empty.
        """
        self._closed = True
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join()

    def __enter__(self) -> LeapWebSocketSource:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- consumer side ---------------------------------------------------------------

    @property
    def dropped(self) -> int:
        """Frames dropped so far because the queue was full."""
        return self._dropped

    def stats(self) -> LeapLiveStats:
        """A consistent snapshot of the counters."""
        with self._cond:
            return LeapLiveStats(
                connected=self._connected,
                frames_received=self._received,
                dropped=self._dropped,
                malformed=self._malformed,
                events=self._events,
                connections=self._connections,
                reconnects=max(self._connections - 1, 0),
                failed_attempts=self._failed_attempts,
                last_error=self._last_error,
                service_version=self._service_version,
                protocol_version=self._protocol_version,
            )

    def poll(self, timeout_s: float | None = 0.0) -> LeapFrame | None:
        """The oldest queued frame, waiting at most ``timeout_s`` (None: until closed).

        Returns
        -------
        LeapFrame or None
            None when nothing arrived in time, or the source is closed and drained.
        """
        if not self._closed:
            self.start()
        with self._cond:
            if not self._cond.wait_for(
                lambda: self._queue or self._stop.is_set(), timeout=timeout_s
            ):
                return None
            return self._queue.popleft() if self._queue else None

    def frames(
        self, *, start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[LeapFrame]:
        """Yield live frames as they arrive, until :meth:`close` (then drain the queue).

        Parameters
        ----------
        start_ns : int, optional
            Skip frames with ``device_time_ns < start_ns``.
        end_ns : int, optional
            Stop at the first frame with ``device_time_ns >= end_ns``. The device clock
            restarts with the service, so prefer a host-time limit in the recorder.

        Yields
        ------
        LeapFrame
            In arrival order, with ``host_time_ns`` set.
        """
        while True:
            frame = self.poll(timeout_s=None)
            if frame is None:
                return
            if end_ns is not None and frame.device_time_ns >= end_ns:
                return
            if start_ns is not None and frame.device_time_ns < start_ns:
                continue
            yield frame

    # -- receiving thread ------------------------------------------------------------

    def _note_error(self, text: str) -> None:
        with self._cond:
            self._last_error = text

    def _run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        delay_s = self.reconnect_initial_s
        while not self._stop.is_set():
            try:
                # proxy=None: never route a loopback service through an environment proxy.
                ws = connect(
                    self.url,
                    open_timeout=self.open_timeout_s,
                    close_timeout=1.0,
                    proxy=None,
                    compression=None,
                    max_size=None,
                )
            except Exception as exc:  # refused, timeout, bad handshake: all mean "retry"
                with self._cond:
                    self._failed_attempts += 1
                    self._last_error = f"connect {self.url}: {type(exc).__name__}: {exc}"
                logger.debug("%s: connection failed (%s); retry in %.2f s", self.url, exc, delay_s)
                if self._stop.wait(delay_s):
                    break
                delay_s = min(2.0 * delay_s, self.reconnect_max_s)
                continue
            with self._cond:
                self._connected = True
                self._connections += 1
                n_before = self._received
            logger.info("%s: connected (connection %d)", self.url, self._connections)
            try:
                with ws:  # closes the connection on the way out
                    self._session(ws)
            except ConnectionClosed as exc:
                self._note_error(f"{self.url}: connection closed: {exc}")
                logger.info("%s: connection closed (%s)", self.url, exc)
            except OSError as exc:
                self._note_error(f"{self.url}: {type(exc).__name__}: {exc}")
                logger.info("%s: connection lost (%s)", self.url, exc)
            finally:
                with self._cond:
                    self._connected = False
                    got_frames = self._received > n_before
            if got_frames:
                delay_s = self.reconnect_initial_s
            if self._stop.wait(delay_s):
                break
            if not got_frames:
                delay_s = min(2.0 * delay_s, self.reconnect_max_s)

    def _session(self, ws: Any) -> None:
        """One connection: greeting, configuration messages, then frames until closed."""
        greeted = False
        self._messages = 0
        while not self._stop.is_set():
            try:
                message = ws.recv(timeout=_POLL_S)
            except TimeoutError:
                continue
            arrival_ns = self._clock()
            self._messages += 1
            if not greeted:
                greeted = True
                for hello in self._hello:
                    ws.send(json.dumps(hello))
                if self._handle_greeting(message):
                    continue
            self._handle(message, arrival_ns)

    def _handle_greeting(self, message: str | bytes) -> bool:
        try:
            obj = json.loads(message)
        except ValueError:
            return False
        if not (isinstance(obj, dict) and "version" in obj and "id" not in obj):
            return False
        version = obj.get("version")
        with self._cond:
            self._service_version = str(obj.get("serviceVersion"))
            self._protocol_version = version if isinstance(version, int) else None
        if version != 6:
            logger.warning(
                "%s: service speaks protocol version %r, armcap expects 6; parsing anyway",
                self.url,
                version,
            )
        return True

    def _malformed_message(self, text: str) -> None:
        with self._cond:
            self._malformed += 1
            self._last_error = text
            n = self._malformed
        if n <= _MALFORMED_LOGGED:
            logger.warning("%s (malformed message %d; skipped)", text, n)

    def _handle(self, message: str | bytes, arrival_ns: int) -> None:
        where = f"{self.url}: connection {self._connections}, message {self._messages}"
        try:
            obj = json.loads(message)
        except ValueError as exc:
            self._malformed_message(f"{where}: not JSON: {exc}")
            return
        if isinstance(obj, dict) and "event" in obj:
            with self._cond:
                self._events += 1
            return
        if not is_leap_tracking_frame(obj):
            found = sorted(obj)[:8] if isinstance(obj, dict) else type(obj).__name__
            self._malformed_message(
                f"{where}: expected a frame (id, timestamp, hands) or an event, found {found}"
            )
            return
        try:
            frame = parse_leap_frame(obj, host_time_ns=arrival_ns, where=where)
        except RecordingFormatError as exc:
            self._malformed_message(str(exc))
            return
        with self._cond:
            if len(self._queue) >= self.queue_size:
                self._queue.popleft()
                self._dropped += 1
            self._queue.append(frame)
            self._received += 1
            self._cond.notify_all()
