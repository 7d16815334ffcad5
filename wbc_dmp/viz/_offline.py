"""An in-process meshcat window: records a scene and returns ``static_html()`` without a server.

meshcat 0.3.2 builds the static page inside its zmq server (``get_scene``), so
``Visualizer.static_html()`` normally needs a running ``meshcat-server``. Writing a replay or
rendering a configuration should not need a process and two sockets, so :class:`OfflineWindow`
stands in for ``meshcat.visualizer.ViewerWindow``: it keeps the server's own scene tree and runs
the server's own ``handle_zmq`` code on each command, so ``static_html()`` returns the very page a
real server would have produced for the same commands (a test holds the two against each other).
"""

from __future__ import annotations

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree
from meshcat.servers.zmqserver import ZMQWebSocketBridge

__all__ = ["OfflineWindow", "offline_visualizer"]


class _Reply:
    """Catches what ``handle_zmq`` would send back over the zmq REP socket."""

    def __init__(self) -> None:
        self.last: bytes | None = None

    def send(self, data: bytes) -> None:
        self.last = data


class OfflineWindow:
    """Drop-in for ``meshcat.visualizer.ViewerWindow`` that keeps the scene in this process.

    Attributes ``tree``, ``zmq_socket`` and ``websocket_pool`` are the ones
    ``ZMQWebSocketBridge.handle_zmq`` uses; no socket is opened.
    """

    web_url = None
    zmq_url = None

    def __init__(self) -> None:
        self.tree = SceneTree()
        self.zmq_socket = _Reply()
        self.websocket_pool: set = set()

    # ``handle_zmq`` forwards each new command to the connected browsers; there are none.
    def forward_to_websockets(self, frames) -> None:  # noqa: D401 - bridge protocol
        return None

    def _handle(self, frames: list[bytes]) -> bytes | None:
        self.zmq_socket.last = None
        ZMQWebSocketBridge.handle_zmq(self, frames)
        return self.zmq_socket.last

    def send(self, command) -> None:
        """Apply one meshcat command (anything with ``lower()``), as ``ViewerWindow.send`` does."""
        data = command.lower()
        reply = self._handle([data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)])
        if reply != b"ok":
            raise RuntimeError(f"meshcat scene rejected {data['type']!r}: {reply!r}")

    def get_scene(self) -> str:
        """The self-contained HTML page of the recorded scene (what ``static_html()`` returns)."""
        scene = self._handle([b"get_scene"])
        if scene is None:
            raise RuntimeError("meshcat bridge returned no scene")
        return scene.decode("utf-8")

    def get_image(self):
        raise RuntimeError("an offline meshcat scene has no browser; use wbc_dmp.viz.render")

    def open(self):
        raise RuntimeError("an offline meshcat scene has no server to open; write static_html()")

    def wait(self):
        raise RuntimeError("an offline meshcat scene has no server")


def offline_visualizer() -> meshcat.Visualizer:
    """A ``meshcat.Visualizer`` backed by an :class:`OfflineWindow` (no server, no socket)."""
    return meshcat.Visualizer(window=OfflineWindow())
