"""A meshcat server process bound to 127.0.0.1 only, started and ended by this project by PID.

``meshcat.Visualizer()`` starts its own ``meshcat-server`` that listens on every interface (its
tornado web server binds 0.0.0.0 and ::) and, when the Python process is killed, outlives it.
:class:`MeshcatServer` instead runs :mod:`wbc_dmp.viz._launcher` (meshcat's own
``ZMQWebSocketBridge`` with the web listener forced to 127.0.0.1) and owns that process:

* it is started with ``start_new_session=True`` (its own process group, so a Ctrl-C in the
  terminal reaches this process only) and ended by PID: SIGTERM to its group, SIGKILL after a
  grace period, then reaped;
* every running server is stopped by ``atexit``, and on SIGTERM/SIGHUP to this process (the
  handler is installed only where the signal still has its default action, stops the servers, then
  lets the default action happen). SIGINT raises ``KeyboardInterrupt`` as usual, which unwinds
  ``with`` blocks and then runs ``atexit``;
* if this process dies without cleaning up (SIGKILL), the launcher notices it has been
  re-parented and exits by itself within about half a second.

Example
-------
>>> with MeshcatServer() as server:          # doctest: +SKIP
...     vis = meshcat.Visualizer(zmq_url=server.zmq_url)
...     print(server.web_url)
"""

from __future__ import annotations

import atexit
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

__all__ = ["MeshcatServer", "running_servers", "stop_all_servers"]

HOST = "127.0.0.1"
_LAUNCHER_MODULE = "wbc_dmp.viz._launcher"

_live: dict[int, MeshcatServer] = {}
_live_lock = threading.RLock()  # re-entrant: the signal handler may run inside a holder
_previous_handlers: dict[int, Any] = {}
_atexit_registered = False


class MeshcatServer:
    """One meshcat zmq/websocket server process, listening on 127.0.0.1 only.

    Parameters
    ----------
    startup_timeout : float
        Seconds to wait for the server to print its URLs.
    stop_timeout : float
        Seconds between SIGTERM and SIGKILL in :meth:`stop`.
    handle_signals : bool
        Install the SIGTERM/SIGHUP clean-up handler (main thread only, and only where the signal
        still has its default action).

    Attributes
    ----------
    pid : int or None
        PID of the server process (also its process-group id) while it runs.
    zmq_url : str or None
        ``tcp://127.0.0.1:PORT`` for ``meshcat.Visualizer(zmq_url=...)``.
    web_url : str or None
        ``http://127.0.0.1:PORT/static/``, the page to open in a browser.
    log_path : Path or None
        The server's stderr (websocket open/close lines, errors); removed by :meth:`stop`.
    """

    def __init__(self, startup_timeout: float = 30.0, stop_timeout: float = 3.0, handle_signals: bool = True) -> None:
        self.startup_timeout = float(startup_timeout)
        self.stop_timeout = float(stop_timeout)
        self.handle_signals = bool(handle_signals)
        self.pid: int | None = None
        self.zmq_url: str | None = None
        self.web_url: str | None = None
        self.log_path: Path | None = None
        self._proc: subprocess.Popen | None = None

    # ------------------------------------------------------------------ life cycle
    def start(self) -> MeshcatServer:
        """Start the process and wait for its URLs; returns ``self``."""
        if self._proc is not None:
            raise RuntimeError("this MeshcatServer is already started")
        _register_cleanup(self.handle_signals)
        fd, log = tempfile.mkstemp(prefix="wbc-dmp-meshcat-", suffix=".log")
        self.log_path = Path(log)
        env = dict(os.environ)  # make this very package importable in the child
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, env.get("PYTHONPATH")]))
        with os.fdopen(fd, "wb") as err:
            proc = subprocess.Popen(
                [sys.executable, "-u", "-m", _LAUNCHER_MODULE, str(os.getpid()), log],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=err,
                env=env,
                start_new_session=True,
                close_fds=True,
            )
        self._proc = proc
        self.pid = proc.pid
        with _live_lock:
            _live[proc.pid] = self
        try:
            lines = _read_lines(proc, 2, self.startup_timeout)
            self.zmq_url = _value(lines, "zmq_url")
            self.web_url = _value(lines, "web_url")
        except BaseException as exc:
            tail = self._log_tail()
            self.stop()
            if isinstance(exc, (KeyboardInterrupt, SystemExit)):
                raise
            raise RuntimeError(f"meshcat server did not start: {exc}\n{tail}") from exc
        finally:
            if proc.stdout is not None:
                proc.stdout.close()
        return self

    def stop(self) -> int | None:
        """End the server (SIGTERM to its process group, then SIGKILL) and reap it.

        Safe to call twice, from ``atexit`` or from a signal handler. Returns the exit status, or
        ``None`` if it was never started.
        """
        proc, self._proc = self._proc, None
        if proc is None:
            return None
        with _live_lock:
            _live.pop(proc.pid, None)
        # poll() is None means the child is not yet reaped, so its PID cannot have been reused.
        if proc.poll() is None:
            _signal_group(proc.pid, signal.SIGTERM)
            try:
                proc.wait(self.stop_timeout)
            except subprocess.TimeoutExpired:
                _signal_group(proc.pid, signal.SIGKILL)
                proc.wait()
        if self.log_path is not None:
            try:
                self.log_path.unlink()
            except OSError:
                pass
        self.pid = None
        return proc.returncode

    @property
    def running(self) -> bool:
        """Whether the server process is alive."""
        return self._proc is not None and self._proc.poll() is None

    def __enter__(self) -> MeshcatServer:
        return self if self._proc is not None else self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def __del__(self) -> None:  # last resort; stop() is the contract
        try:
            if self._proc is not None:
                self.stop()
        except Exception:
            pass

    def __repr__(self) -> str:
        state = f"pid={self.pid} web_url={self.web_url}" if self.running else "stopped"
        return f"<MeshcatServer {state}>"

    def _log_tail(self, n: int = 2000) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-n:]  # type: ignore[union-attr]  # None: caught
        except (OSError, AttributeError):
            return ""


def running_servers() -> list[MeshcatServer]:
    """Servers started by this process and not yet stopped."""
    with _live_lock:
        return list(_live.values())


def stop_all_servers() -> None:
    """Stop every server this process started (what ``atexit`` and the signal handler call)."""
    for server in running_servers():
        try:
            server.stop()
        except Exception:
            pass


# ---------------------------------------------------------------------- helpers
def _signal_group(pid: int, signum: int) -> None:
    try:
        os.killpg(pid, signum)  # start_new_session=True: the server leads group `pid`
    except ProcessLookupError:
        pass
    except PermissionError:
        os.kill(pid, signum)


def _read_lines(proc: subprocess.Popen, n: int, timeout: float) -> list[str]:
    """Read ``n`` lines from the child's stdout, failing on timeout or early exit."""
    deadline = time.monotonic() + timeout
    buf = b""
    out = proc.stdout
    assert out is not None  # started with stdout=PIPE
    with selectors.DefaultSelector() as sel:
        sel.register(out, selectors.EVENT_READ)
        while buf.count(b"\n") < n:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no URLs after {timeout:.0f} s (got {buf!r})")
            if not sel.select(min(left, 0.2)):
                if proc.poll() is not None:
                    raise RuntimeError(f"server exited with status {proc.returncode}")
                continue
            chunk = os.read(out.fileno(), 4096)
            if not chunk:
                proc.wait(1.0)
                raise RuntimeError(f"server exited with status {proc.returncode} (got {buf!r})")
            buf += chunk
    return buf.decode("utf-8", "replace").splitlines()[:n]


def _value(lines: list[str], key: str) -> str:
    for line in lines:
        if line.startswith(key + "="):
            return line.split("=", 1)[1].strip()
    raise RuntimeError(f"server did not report {key}: {lines!r}")


def _register_cleanup(handle_signals: bool) -> None:
    global _atexit_registered
    if not _atexit_registered:
        atexit.register(stop_all_servers)
        _atexit_registered = True
    if not handle_signals or threading.current_thread() is not threading.main_thread():
        return
    for signum in (signal.SIGTERM, signal.SIGHUP):
        if signum in _previous_handlers:
            continue
        current = signal.getsignal(signum)
        if current is not signal.SIG_DFL:
            continue  # someone else owns this signal; atexit still applies if they exit cleanly
        _previous_handlers[signum] = current
        signal.signal(signum, _on_signal)


def _on_signal(signum, frame) -> None:
    stop_all_servers()
    previous = _previous_handlers.pop(signum, signal.SIG_DFL)
    signal.signal(signum, previous)
    if callable(previous):
        previous(signum, frame)
    elif previous == signal.SIG_DFL:
        os.kill(os.getpid(), signum)  # end the way the default action would
