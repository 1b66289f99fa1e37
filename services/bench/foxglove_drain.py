"""A Foxglove WebSocket client that subscribes to every channel a server advertises and counts what it receives:
the load a Foxglove app watching ``splc view`` puts on it, for the latency bench."""
from __future__ import annotations

import json
import threading
import time

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]  # the SDK's server speaks the protocol under its newer name


class FoxgloveDrain:
    """Connects to ``url`` (retrying until ``timeout_s``) on a thread of its own; ``messages`` counts data frames."""

    def __init__(self, url: str, timeout_s: float = 20.0) -> None:
        self.url, self.timeout_s = url, timeout_s
        self.messages = 0
        self.channels: set[int] = set()
        self.connected = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="foxglove-drain", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from websockets.sync.client import connect

        deadline = time.monotonic() + self.timeout_s
        while not self._stop.is_set():
            try:
                ws = connect(self.url, subprotocols=SUBPROTOCOLS, open_timeout=2, max_size=None)  # type: ignore[arg-type]
                break
            except OSError:
                if time.monotonic() > deadline:
                    return
                time.sleep(0.2)
        else:
            return
        self.connected.set()
        with ws:
            while not self._stop.is_set():
                try:
                    frame = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                except Exception:  # the server went away: the bench is ending
                    return
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op.get("op") == "advertise":
                        subs = [{"id": c["id"], "channelId": c["id"]} for c in op["channels"] if c["id"] not in self.channels]
                        self.channels.update(c["id"] for c in op["channels"])
                        if subs:
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                else:
                    self.messages += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
