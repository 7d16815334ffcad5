"""Child process: meshcat 0.3.2's zmq/websocket bridge, every socket bound to 127.0.0.1.

Run by :class:`wbc_dmp.viz.server.MeshcatServer` as
``python -m wbc_dmp.viz._launcher PARENT_PID [LOG_PATH]``; not meant to be started by hand.

Why a launcher: ``meshcat.servers.zmqserver.ZMQWebSocketBridge`` binds its zmq REP socket to
``tcp://{host}:{port}`` (host defaults to 127.0.0.1) but serves the web page with
``tornado.web.Application.listen(port)``, whose address ``None`` means every interface (0.0.0.0
and ::). meshcat offers no option for that address, so this process wraps
``Application.listen`` to force ``address="127.0.0.1"`` before the bridge is built, and then runs
the bridge unchanged (its port search, 6000+ for zmq and 7000+ for the web page, still applies).

It prints ``zmq_url=...`` and ``web_url=...`` on stdout (as ``meshcat-server`` does), then points
stdout at /dev/null so an unread pipe can never block it. It ends on SIGTERM/SIGINT, and by
itself within about half a second once its parent is gone (re-parenting changes ``getppid()``),
which covers a parent killed with SIGKILL; then it also removes its log file (LOG_PATH, its
stderr), which the parent would otherwise have removed.
"""

from __future__ import annotations

import os
import signal
import sys

HOST = "127.0.0.1"
WATCHDOG_MS = 250


def _bind_tornado_to(host: str) -> None:
    import tornado.web

    original = tornado.web.Application.listen

    def listen(self, port, address=None, *args, **kwargs):
        return original(self, port, host, *args, **kwargs)

    listen.__wrapped__ = original  # type: ignore[attr-defined]
    tornado.web.Application.listen = listen  # type: ignore[method-assign]


def main(argv: list[str]) -> int:
    parent_pid = int(argv[1]) if len(argv) > 1 else os.getppid()
    log_path = argv[2] if len(argv) > 2 else None
    _bind_tornado_to(HOST)

    import tornado.ioloop
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    bridge = ZMQWebSocketBridge(host=HOST)
    sys.stdout.write(f"zmq_url={bridge.zmq_url}\nweb_url={bridge.web_url}\n")
    sys.stdout.flush()
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)

    loop = tornado.ioloop.IOLoop.current()

    for signum in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        loop.asyncio_loop.add_signal_handler(signum, loop.stop)  # type: ignore[attr-defined]  # AsyncIOMainLoop

    orphaned = []

    def watchdog() -> None:
        if os.getppid() != parent_pid:
            orphaned.append(True)
            loop.stop()

    tornado.ioloop.PeriodicCallback(watchdog, WATCHDOG_MS).start()
    watchdog()
    bridge.run()
    if orphaned and log_path:
        try:
            os.unlink(log_path)
        except OSError:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
