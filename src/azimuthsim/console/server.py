"""The live console's web server: Starlette (ASGI) on uvicorn, the page at ``/`` (its files
under ``/static/``, shipped in the package), one WebSocket at ``/ws`` (docs/console-protocol.md).

One simulation (console.live.LiveSession), many pages. The simulation loop (:class:`Hub`)
runs in the event loop: every 1/FRAME_HZ s of wall time it advances the session to the wall
clock and offers the new frame to every page. A page's sender keeps only the newest frame it
has not sent yet (a slot, not a queue): a page that reads slowly or stalls loses frames, never
slows the simulation, and its backlog cannot grow (frames_dropped says how many it missed).
Replies to a page's controls (ack, error) go only to that page, in order, from a bounded
deque. Messages over :data:`MAX_MESSAGE_BYTES` are refused by uvicorn; malformed or
out-of-range ones get an error back and change nothing.

The wall clock is read here, by the pacing, and nowhere in the simulation: the session is
handed the time (console.live).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import socket
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Callable, Iterator
from importlib import resources
from pathlib import Path
from typing import Any

from azimuthsim.console.live import FRAME_HZ, LiveSession

MAX_MESSAGE_BYTES = 64 * 1024
"""The largest WebSocket message a page may send (a control is some 100 bytes)."""

MAX_REPLIES = 64
"""Replies kept for a page that does not read them (the oldest are dropped)."""

CONTROL_RATE_PER_S = 20.0
CONTROL_BURST = 40
"""A page may send 20 controls a second, 40 at once (a token bucket); beyond, each gets an
error and changes nothing: one page cannot flood the simulation (a weather control rebuilds
an hour of environment, some 80 ms)."""


def static_dir() -> Path:
    return Path(str(resources.files("azimuthsim.console").joinpath("static")))


class Client:
    """One connected page: its newest unsent frame, its replies, and the counts."""

    def __init__(self, send: Callable[[str], Any]) -> None:
        self._send = send
        self.frame: str | None = None
        self.replies: deque[str] = deque(maxlen=MAX_REPLIES)
        self.wake = asyncio.Event()
        self.dropped = 0
        self._tokens = float(CONTROL_BURST)
        self._tokens_at: float | None = None

    def allow(self, now_s: float) -> bool:
        """One more control from this page, within its rate (the token bucket)?"""
        if self._tokens_at is not None:
            self._tokens = min(float(CONTROL_BURST), self._tokens + CONTROL_RATE_PER_S
                               * max(0.0, now_s - self._tokens_at))
        self._tokens_at = now_s
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return True

    def offer(self, frame: str) -> None:
        if self.frame is not None:
            self.dropped += 1
        self.frame = frame
        self.wake.set()

    def reply(self, message: dict[str, Any]) -> None:
        self.replies.append(json.dumps(message))
        self.wake.set()

    async def run(self) -> None:
        """Send the replies, then the newest frame, whenever there is something."""
        while True:
            await self.wake.wait()
            self.wake.clear()
            while self.replies:
                await self._send(self.replies.popleft())
            if self.frame is not None:
                frame, self.frame = self.frame, None
                # the page's own count of frames it missed, spliced into the shared text
                await self._send(f'{frame[:-1]}, "frames_dropped": {self.dropped}}}')


class Hub:
    """The simulation loop and the pages watching it."""

    def __init__(self, session: LiveSession, clock: Callable[[], float] = time.monotonic,
                 on_failure: Callable[[], None] | None = None) -> None:
        self.session = session
        self.clients: set[Client] = set()
        self._clock = clock
        self._on_failure = on_failure
        self.failed: str | None = None  # why the simulation stopped, if it did
        self._skipped = 0

    def now(self) -> float:
        return self._clock()

    def broadcast(self, message: dict[str, Any]) -> None:
        for c in list(self.clients):
            c.reply(message)

    def step(self) -> None:
        """One frame: advance to the clock, encode, offer to every page. Actions the engine
        had to skip when they came due (an earlier one of the same tick changed the state)
        are told to every page as errors."""
        self.session.tick(self._clock())
        for note in self.session.skipped_since(self._skipped):
            self.broadcast({"type": "error", "message": note})
            self._skipped += 1
        frame = json.dumps(self.session.state())
        for c in list(self.clients):
            c.offer(frame)

    async def run(self) -> None:
        """The 10 Hz loop, until cancelled, or until the simulation fails (a divergence):
        then every page is told why, and the server is asked to stop."""
        period = 1.0 / FRAME_HZ
        due = self._clock()
        while True:
            try:
                self.step()
            except Exception as exc:  # the diagnosis, to the pages and to the command
                self.failed = " ".join(str(exc).split()) or type(exc).__name__
                self.broadcast({"type": "error",
                                "message": f"the simulation stopped: {self.failed}"})
                await asyncio.sleep(0.5)  # let the pages get it
                if self._on_failure is not None:
                    self._on_failure()
                return
            due += period
            delay = due - self._clock()
            if delay < 0.0:  # behind: start afresh rather than burst
                due = self._clock()
                delay = 0.0
            await asyncio.sleep(delay)


def create_app(session: LiveSession, on_stop: Callable[[], None] | None = None,
               host_names: tuple[str, ...] | None = None) -> Any:
    """The ASGI application serving ``session``; ``host_names``: as :func:`same_origin`."""
    from starlette.applications import Starlette
    from starlette.responses import FileResponse
    from starlette.routing import Mount, Route, WebSocketRoute
    from starlette.staticfiles import StaticFiles
    from starlette.websockets import WebSocket, WebSocketDisconnect

    def stop_server() -> None:
        server = getattr(app.state, "server", None)
        if server is not None:
            server.should_exit = True

    hub = Hub(session, on_failure=stop_server)
    static = static_dir()

    async def index(request: Any) -> Any:
        del request
        return FileResponse(static / "index.html", headers={"Cache-Control": "no-store"})

    async def ws_endpoint(websocket: WebSocket) -> None:
        if not same_origin(websocket.headers.get("origin"), websocket.headers.get("host"),
                           host_names):
            # a page of another site in the user's browser must not drive the simulation
            await websocket.close(code=1008)
            return
        await websocket.accept()
        client = Client(websocket.send_text)
        await websocket.send_text(json.dumps(session.hello()))
        hub.clients.add(client)
        sender = asyncio.create_task(client.run())
        try:
            while True:
                message = await websocket.receive()
                if message["type"] == "websocket.disconnect":
                    break
                text = message.get("text")
                if text is None:
                    client.reply({"type": "error", "message": "controls are JSON text "
                                  "messages, got a binary one"})
                    continue
                if not client.allow(hub.now()):
                    client.reply({"type": "error", "message": "too many controls: at most "
                                  f"{CONTROL_RATE_PER_S:g} a second; this one was not applied"})
                    continue
                try:
                    msg = json.loads(text)
                except (ValueError, RecursionError) as exc:
                    client.reply({"type": "error", "message": f"not JSON: {str(exc)[:80]}"})
                    continue
                try:
                    reply = session.control(msg)
                except Exception as exc:  # a control the checks missed: said, not fatal
                    reply = {"type": "error", "message": f"control refused: "
                             f"{type(exc).__name__}: {str(exc)[:80]}"}
                client.reply(reply)
        except WebSocketDisconnect:
            pass
        finally:
            hub.clients.discard(client)
            sender.cancel()

    @contextlib.asynccontextmanager
    async def lifespan(app: Any) -> AsyncIterator[None]:
        del app
        task = asyncio.create_task(hub.run())
        try:
            yield
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task
            if on_stop is not None:
                on_stop()

    app = Starlette(routes=[Route("/", index), WebSocketRoute("/ws", ws_endpoint),
                            Mount("/static", StaticFiles(directory=static), name="static")],
                    lifespan=lifespan)
    app.state.hub = hub
    return app


LOOPBACK_NAMES = ("127.0.0.1", "localhost", "[::1]")


def same_origin(origin: str | None, host: str | None,
                host_names: tuple[str, ...] | None = None) -> bool:
    """A WebSocket from the page this server served (or from a client that sends no Origin,
    a script), not from a page of another site: the Origin's host and port are the Host's.
    ``host_names``: the names the Host may have (a server on a loopback address: the loopback
    names, so that a site whose name is made to resolve to 127.0.0.1, DNS rebinding, is
    refused too); None: any."""
    from urllib.parse import urlsplit

    if host_names is not None:
        name = (host or "").rsplit(":", 1)[0] if not (host or "").endswith("]") else host
        if name not in host_names:
            return False
    if origin is None:
        return True
    try:
        parts = urlsplit(origin)
    except ValueError:
        return False
    return bool(parts.netloc) and parts.netloc == (host or "")


def bind(host: str, port: int) -> socket.socket:
    """The listening socket (OSError: the address is taken, or not this machine's)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        sock.listen(64)
    except OSError:
        sock.close()
        raise
    sock.set_inheritable(True)
    return sock


def serve(app: Any, sock: socket.socket) -> None:
    """Run until Ctrl-C (SIGINT) or SIGTERM; uvicorn shuts down cleanly, the lifespan's end
    stops the simulation. The signal is taken as the way to stop (uvicorn would raise it again
    once shut down, and the command would end as interrupted, its recording thrown away)."""
    import uvicorn

    class _Server(uvicorn.Server):
        @contextlib.contextmanager
        def capture_signals(self) -> Iterator[None]:
            if threading.current_thread() is not threading.main_thread():
                yield
                return
            previous = {s: signal.signal(s, self.handle_exit)
                        for s in (signal.SIGINT, signal.SIGTERM)}
            try:
                yield
            finally:
                for s, h in previous.items():
                    signal.signal(s, h)

    config = uvicorn.Config(app, log_level="warning", ws_max_size=MAX_MESSAGE_BYTES,
                            lifespan="on", ws_ping_interval=20.0, ws_ping_timeout=20.0)
    server = _Server(config)
    app.state.server = server  # the hub stops it if the simulation fails
    server.run(sockets=[sock])
