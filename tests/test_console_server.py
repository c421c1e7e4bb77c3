"""The console's server (azimuthsim.console.server): the page and its files, the WebSocket
protocol (hello, frames, acks, errors), two pages on one simulation, a page that leaves, and a
page that stalls without slowing the simulation (docs/console-protocol.md)."""

from __future__ import annotations

import asyncio
import json

import pytest

pytest.importorskip("starlette")
from starlette.testclient import TestClient

from azimuthsim.console.live import LiveSession
from azimuthsim.console.server import Client, Hub, create_app
from azimuthsim.dp.scenario import load_scenario

SC = load_scenario("station-keeping")


def next_of(ws, kind: str, limit: int = 200) -> dict:
    for _ in range(limit):
        m = json.loads(ws.receive_text())
        if m["type"] == kind:
            return m
    raise AssertionError(f"no {kind} message in {limit}")


def test_page_files_and_protocol() -> None:
    app = create_app(LiveSession(SC, speed=5.0))
    with TestClient(app) as client:
        page = client.get("/")
        assert page.status_code == 200 and "<svg" in page.text
        for name in ("console.js", "console.css"):
            assert client.get(f"/static/{name}").status_code == 200
        assert "http" not in page.text.split("<body")[0].replace("http-equiv", "")  # no CDN
        with client.websocket_connect("/ws") as ws:
            hello = json.loads(ws.receive_text())
            assert hello["type"] == "hello" and hello["scenario"] == "station-keeping"
            assert [t["name"] for t in hello["thrusters"]] == [s.name for s in SC.thrusters]
            assert len(hello["vessel"]["hull_b_m"]) > 4
            a, b = next_of(ws, "state"), next_of(ws, "state")
            assert b["seq"] > a["seq"] and b["t_s"] >= a["t_s"]
            assert "frames_dropped" in b
            ws.send_text(json.dumps({"type": "setpoint", "north_m": 3, "east_m": 4}))
            ack = next_of(ws, "ack")
            assert ack["request"]["north_m"] == 3 and ack["applies_at_s"] >= a["t_s"]
            for bad in ("{not json", json.dumps({"type": "warp"}),
                        json.dumps({"type": "setpoint", "north_m": "n", "east_m": 0})):
                ws.send_text(bad)
                err = next_of(ws, "error")
                assert err["message"] and "\n" not in err["message"]
            ws.send_bytes(b"\x00\x01")
            assert "binary" in next_of(ws, "error")["message"]
            # the setpoint took effect at its outer tick
            for _ in range(400):
                st = next_of(ws, "state")
                if st["t_s"] >= ack["applies_at_s"] + 0.1:
                    break
            assert st["setpoint"]["north_m"] == 3 and st["setpoint"]["east_m"] == 4


def test_two_pages_watch_one_simulation_and_one_leaves() -> None:
    app = create_app(LiveSession(SC, speed=5.0))
    with TestClient(app) as client, client.websocket_connect("/ws") as one:
        next_of(one, "hello")
        with client.websocket_connect("/ws") as two:
            next_of(two, "hello")
            a, b = next_of(one, "state"), next_of(two, "state")
            assert abs(a["t_s"] - b["t_s"]) < 5.0  # the same simulation
            two.send_text(json.dumps({"type": "pause"}))
            next_of(two, "ack")
            assert next_of(one, "state")["paused"] or next_of(one, "state")["paused"]
        # the second page has gone; the first goes on getting frames
        one.send_text(json.dumps({"type": "resume"}))
        next_of(one, "ack")
        t0 = next_of(one, "state")["t_s"]
        for _ in range(100):
            if next_of(one, "state")["t_s"] > t0:
                break
        else:
            raise AssertionError("the simulation stopped when a page left")
        assert len(app.state.hub.clients) == 1


def test_a_stalled_page_drops_frames_not_time() -> None:
    """A page whose socket never drains: its sender blocks, its slot keeps only the newest
    frame, and the simulation loop goes on at full rate (a fake clock: 20 s of frames)."""

    async def scenario() -> tuple[int, int, float, int]:
        now = [0.0]
        hub = Hub(LiveSession(SC, speed=1.0), clock=lambda: now[0])
        blocked = asyncio.Event()

        async def never(text: str) -> None:  # the stalled page's socket
            await blocked.wait()

        sent: list[str] = []

        async def fine(text: str) -> None:
            sent.append(text)

        stalled, healthy = Client(never), Client(fine)
        hub.clients |= {stalled, healthy}
        tasks = [asyncio.create_task(c.run()) for c in (stalled, healthy)]
        for _ in range(200):
            now[0] += 0.1
            hub.step()
            await asyncio.sleep(0)
        for t in tasks:
            t.cancel()
        return stalled.dropped, healthy.dropped, hub.session.time_s, len(sent)

    dropped_stalled, dropped_healthy, t_s, n_sent = asyncio.run(scenario())
    assert t_s == pytest.approx(20.0 - 0.1, abs=0.11)  # time went on at the clock's pace
    assert dropped_stalled >= 195  # all but the one it is stuck on and the newest
    assert dropped_healthy == 0 and n_sent == 200


def test_a_page_of_another_site_is_refused_and_a_flood_is_limited() -> None:
    from starlette.websockets import WebSocketDisconnect

    app = create_app(LiveSession(SC, speed=1.0))
    with TestClient(app) as client:
        with pytest.raises(WebSocketDisconnect), client.websocket_connect(
                "/ws", headers={"origin": "https://evil.example"}) as ws:
            ws.receive_text()
        with client.websocket_connect("/ws", headers={"origin": "http://testserver"}) as ws:
            next_of(ws, "hello")
            for _ in range(60):
                ws.send_text(json.dumps({"type": "heading", "heading_deg": 5}))
            kinds = [next_of(ws, "ack")["type"]]
            replies = []
            while len(replies) < 59:
                m = json.loads(ws.receive_text())
                if m["type"] in ("ack", "error"):
                    replies.append(m)
            errors = [r for r in replies if r["type"] == "error"]
            assert kinds and 10 <= len(errors) <= 30  # some 40 at once pass, the rest wait
            assert all("too many controls" in e["message"] for e in errors)
        with client.websocket_connect("/ws") as ws:  # a fresh page: its own rate
            next_of(ws, "hello")
            ws.send_text("[" * 30_000 + "]" * 30_000)
            assert "not JSON" in next_of(ws, "error")["message"]


def test_a_failing_simulation_tells_the_pages_and_stops() -> None:
    async def scenario() -> tuple[str | None, list[str], bool]:
        now = [0.0]
        stopped = []
        hub = Hub(LiveSession(SC, speed=1.0), clock=lambda: now[0],
                  on_failure=lambda: stopped.append(True))
        got: list[str] = []

        async def page(text: str) -> None:
            got.append(text)

        c = Client(page)
        hub.clients.add(c)
        sender = asyncio.create_task(c.run())

        def boom(wall_s: float) -> bool:
            raise RuntimeError("DP simulation diverged at t = 1 s (vessel state ...)")

        hub.session.tick = boom  # type: ignore[method-assign]
        await hub.run()
        sender.cancel()
        return hub.failed, got, bool(stopped)

    failed, got, stopped = asyncio.run(scenario())
    assert failed is not None and "diverged" in failed and stopped
    assert any("the simulation stopped" in json.loads(g)["message"] for g in got
               if json.loads(g)["type"] == "error")


def test_origin_and_host_rules() -> None:
    from azimuthsim.console.server import LOOPBACK_NAMES, same_origin

    assert same_origin(None, "127.0.0.1:8050", LOOPBACK_NAMES)  # a script, no Origin
    assert same_origin("http://127.0.0.1:8050", "127.0.0.1:8050", LOOPBACK_NAMES)
    assert same_origin("http://localhost:8050", "localhost:8050", LOOPBACK_NAMES)
    assert same_origin("http://[::1]:8050", "[::1]:8050", LOOPBACK_NAMES)
    assert not same_origin("https://evil.example", "127.0.0.1:8050", LOOPBACK_NAMES)
    assert not same_origin("http://127.0.0.1:9999", "127.0.0.1:8050", LOOPBACK_NAMES)
    # DNS rebinding: a foreign name resolved to the loopback address, Origin and Host agreeing
    assert not same_origin("http://evil.example:8050", "evil.example:8050", LOOPBACK_NAMES)
    assert not same_origin(None, "evil.example:8050", LOOPBACK_NAMES)
    assert same_origin("http://evil.example:8050", "evil.example:8050", None)  # not loopback
