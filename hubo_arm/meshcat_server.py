"""The Meshcat server child of ``hubo-arm view``, bound to one interface (localhost by default).

Meshcat's own server listens for browsers on every interface; this one serves the same
viewer but only on ``--host`` (the ZeroMQ command socket always stays on 127.0.0.1),
and exits when its parent process is gone, so a killed ``hubo-arm view`` never leaves
a server answering on the port. ``start`` launches it and returns the process and URLs.
"""

from __future__ import annotations

import argparse
import os
import select
import subprocess
import sys
import tempfile
import time
import warnings

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
PARENT_POLL_MS = 500  # how often the child checks that its parent is alive
START_TIMEOUT = 30.0  # s to wait for the server's URLs


def is_local(host: str) -> bool:
    """True if ``host`` is a loopback address (reachable from this machine only)."""
    return host in LOCAL_HOSTS or host.startswith("127.")


def _bridge_class():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LocalBridge(ZMQWebSocketBridge):
        """Meshcat's bridge whose web server listens on ``web_host`` only."""

        web_host = "127.0.0.1"

        def make_app(self):
            app = super().make_app()
            listen = app.listen
            app.listen = lambda port, **kw: listen(port, address=self.web_host, **kw)
            return app

    return LocalBridge


def main(argv: list[str] | None = None) -> None:
    """Run the server: prints ``zmq_url=...`` and ``web_url=...``, then serves until killed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--parent", type=int, default=None,
                        help="exit when this process id is no longer the parent")
    args = parser.parse_args(argv)
    import tornado.ioloop

    bridge_class = _bridge_class()
    bridge_class.web_host = args.host
    bridge = bridge_class(host="127.0.0.1")  # the ZeroMQ socket: local only
    shown = f"[{args.host}]" if ":" in args.host else args.host
    bridge.web_url = f"http://{shown}:{bridge.fileserver_port}/static/"
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)  # nobody reads the pipe any more: never block on a full one
    if args.parent is not None:
        def check_parent() -> None:
            if os.getppid() != args.parent:
                tornado.ioloop.IOLoop.current().stop()

        tornado.ioloop.PeriodicCallback(check_parent, PARENT_POLL_MS).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


def start(host: str = "127.0.0.1", timeout: float = START_TIMEOUT) -> tuple[
    subprocess.Popen, str, str
]:
    """Start the server child on ``host``: (process, zmq_url, web_url); OSError on failure."""
    errors = tempfile.TemporaryFile()  # a file, not a pipe: a chatty child never blocks on it
    proc = subprocess.Popen(
        [sys.executable, "-u", "-m", "hubo_arm.meshcat_server", "--host", host,
         "--parent", str(os.getpid())],
        stdout=subprocess.PIPE, stderr=errors, start_new_session=True,
    )
    fd = proc.stdout.fileno()
    buffer = b""
    deadline = time.monotonic() + timeout
    while b"web_url=" not in buffer or not buffer.endswith(b"\n"):
        ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
        chunk = os.read(fd, 4096) if ready else b""
        if not chunk:
            stop(proc)
            errors.seek(0)
            lines = errors.read().decode("utf-8", "replace").strip().splitlines()
            reason = lines[-1] if lines else (
                f"exit code {proc.returncode}" if ready else f"no answer within {timeout:g} s")
            raise OSError(f"the Meshcat server on {host} could not start: {reason}")
        buffer += chunk
    urls = dict(line.partition("=")[::2] for line in buffer.decode().splitlines() if "=" in line)
    return proc, urls["zmq_url"], urls["web_url"]


def stop(proc: subprocess.Popen | None, timeout: float = 5.0) -> None:
    """Terminate the server child (kill it if it does not exit within ``timeout`` s)."""
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


if __name__ == "__main__":  # pragma: no cover - run as the child process
    main()
