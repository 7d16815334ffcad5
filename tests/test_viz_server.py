"""The meshcat server: bound to 127.0.0.1 only (read from the kernel's socket table), and gone
after its context manager, after SIGTERM/SIGINT/SIGKILL to its parent, and at a normal exit."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
import urllib.request

import pytest

from wbc_dmp.viz.server import MeshcatServer, running_servers

LISTEN = "0A"  # TCP_LISTEN in /proc/net/tcp*


# --------------------------------------------------------------------- socket table
def _socket_inodes(pid: int) -> set[int]:
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(int(link[8:-1]))
    return inodes


def _decode_ipv4(hex_addr: str) -> str:
    return socket.inet_ntop(socket.AF_INET, bytes.fromhex(hex_addr)[::-1])


def _decode_ipv6(hex_addr: str) -> str:
    raw = bytes.fromhex(hex_addr)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words)


def listening_sockets(pid: int) -> list[tuple[str, str, int]]:
    """(table, address, port) of every TCP socket in LISTEN held by ``pid``."""
    inodes = _socket_inodes(pid)
    found = []
    for table, decode in (("tcp", _decode_ipv4), ("tcp6", _decode_ipv6)):
        try:
            lines = open(f"/proc/net/{table}").read().splitlines()[1:]
        except FileNotFoundError:
            continue
        for line in lines:
            fields = line.split()
            local, state, inode = fields[1], fields[3], int(fields[9])
            if inode in inodes and state == LISTEN:
                addr, port = local.split(":")
                found.append((table, decode(addr), int(port, 16)))
    return found


def _port(url: str) -> int:
    return int(url.rsplit(":", 1)[1].split("/")[0])


def _refused(host: str, port: int, family=socket.AF_INET) -> bool:
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.settimeout(2.0)
        try:
            s.connect((host, port))
        except (ConnectionRefusedError, OSError):
            return True
        return False


def test_server_listens_on_loopback_only():
    with MeshcatServer() as server:
        zmq_port, web_port = _port(server.zmq_url), _port(server.web_url)
        assert server.zmq_url.startswith("tcp://127.0.0.1:")
        assert server.web_url.startswith("http://127.0.0.1:")
        table = listening_sockets(server.pid)
        assert sorted(table) == sorted([("tcp", "127.0.0.1", zmq_port), ("tcp", "127.0.0.1", web_port)]), table

        if shutil.which("ss"):
            out = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True).stdout
            mine = [ln.split()[3] for ln in out.splitlines() if f"pid={server.pid}," in ln]
            if mine:  # ss -p needs privileges to name the process; /proc above is the check
                expected = [f"127.0.0.1:{zmq_port}", f"127.0.0.1:{web_port}"]
                assert sorted(mine) == sorted(expected), out

        # What the bindings mean: the page is served on 127.0.0.1 ...
        with urllib.request.urlopen(server.web_url, timeout=5) as resp:
            assert resp.status == 200 and b"MeshCat" in resp.read()
        # ... and refused on any other address, even others of the loopback net.
        for port in (zmq_port, web_port):
            assert _refused("127.0.0.2", port)
            if socket.has_ipv6:
                assert _refused("::1", port, socket.AF_INET6)


def _gone(pid: int, timeout: float = 5.0) -> bool:
    """Whether ``pid`` (a launcher) has ended; a zombie awaiting its reaper counts as ended."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                state = fh.read().rsplit(")", 1)[1].split()[0]
            cmdline = open(f"/proc/{pid}/cmdline", "rb").read()
            if state in ("Z", "X") or b"wbc_dmp.viz._launcher" not in cmdline:
                return True
        except FileNotFoundError:
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)


def test_context_manager_ends_the_process():
    with MeshcatServer() as server:
        pid = server.pid
        assert server.running and not _gone(pid, 0)
        assert server in running_servers()
    assert _gone(pid, 0), f"server {pid} still running after the with block"
    assert not os.path.exists(f"/proc/{pid}")  # reaped by us, not left as a zombie
    assert server not in running_servers()
    server.stop()  # idempotent


_PARENT = textwrap.dedent("""
    import sys, time
    from wbc_dmp.viz.server import MeshcatServer
    mode = sys.argv[1]
    if mode == "exit":
        server = MeshcatServer().start()     # never stopped by hand: atexit must do it
        print(server.pid, flush=True)
        sys.stdin.readline()
        sys.exit(0)
    with MeshcatServer() as server:
        print(server.pid, flush=True)
        time.sleep(120)
""")


@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "SIGKILL", "exit"])
def test_no_server_left_after_parent_ends(how):
    """A subprocess plays the project's process; ending it in any way ends its server."""
    parent = subprocess.Popen(
        [sys.executable, "-c", _PARENT, "exit" if how == "exit" else "with"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        pid = int(parent.stdout.readline())
        assert listening_sockets(pid), "server not listening"
        if how == "exit":
            parent.stdin.write("\n")
            parent.stdin.flush()
        else:
            parent.send_signal(getattr(signal, how))
        parent.wait(15)
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    expected = {"SIGTERM": -signal.SIGTERM, "SIGINT": -signal.SIGINT, "SIGKILL": -signal.SIGKILL, "exit": 0}[how]
    assert parent.returncode == expected, parent.stderr.read()
    # SIGKILL leaves no chance to clean up: the launcher's parent watchdog ends it (< 1 s).
    assert _gone(pid, 5.0), f"server {pid} survived its parent ({how})"
