"""A Ray cluster on this machine's loopback interface, for tests and benchmarks: a head and
further worker nodes started with ``ray start``, token authentication on, every process it
started stopped by its pid.

Run it inside a network namespace of its own (``unshare -n``, then ``ip link set lo up``):
Ray binds the machine's interface address even when told 127.0.0.1, and in a namespace
whose only interface is loopback nothing leaves the machine. :meth:`LoopbackCluster.start`
refuses to run where another interface is up.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

_PR_SET_CHILD_SUBREAPER = 36


def _interfaces_up() -> List[str]:
    """The interfaces of this network namespace other than loopback (netlink, not /sys,
    which shows the namespace it was mounted in)."""
    import socket

    return [name for _, name in socket.if_nameindex() if name != "lo"]


def _descendants(pid: int) -> List[int]:
    """Every live descendant of ``pid`` (from /proc: children of each task)."""
    out: List[int] = []
    todo = [pid]
    while todo:
        p = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{p}/task")
        except OSError:
            continue
        for t in tasks:
            try:
                with open(f"/proc/{p}/task/{t}/children", encoding="ascii") as f:
                    kids = [int(x) for x in f.read().split()]
            except OSError:
                continue
            for k in kids:
                if k not in out:
                    out.append(k)
                    todo.append(k)
    return out


class LoopbackCluster:
    """``nodes`` Ray nodes (the first the head) of ``cpus`` CPUs each on 127.0.0.1.

    ``env`` is added to the nodes' environment (e.g. ``PYTHONPATH`` for a job kind of
    the caller's). The auth token is generated into ``folder`` and this process's
    ``RAY_AUTH_TOKEN_PATH`` points at it, so a driver here connects to :attr:`address`.
    """

    def __init__(self, folder: str, nodes: int = 2, cpus: int = 1, port: int = 6379,
                 env: Optional[Dict[str, str]] = None):  # fmt: skip
        self.folder = folder
        self.nodes = nodes
        self.cpus = cpus
        self.port = port
        self.env = dict(env or {})
        self.pids: List[int] = []
        self.address = f"127.0.0.1:{port}"
        # Ray's socket paths must stay short (108 bytes), so its own folder is in /tmp.
        self.temp_dir = tempfile.mkdtemp(prefix="sp-ray-", dir="/tmp")

    def _ray(self, *args: str) -> None:
        env = {**os.environ, **self.env}
        cmd = [sys.executable, "-m", "ray.scripts.scripts", *args]
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            raise RuntimeError(f"ray {' '.join(args)} failed ({r.returncode}):\n{r.stderr[-3000:]}")

    def start(self) -> "LoopbackCluster":
        up = _interfaces_up()
        if up:
            raise RuntimeError(
                f"network interfaces {', '.join(up)} are up: run inside a network namespace "
                "of loopback only (unshare -n, then ip link set lo up)"
            )
        # The nodes' daemons outlive `ray start`; as a subreaper this process inherits them,
        # so it knows every pid it must stop.
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_CHILD_SUBREAPER)")
        home = os.path.join(self.folder, "home")
        os.makedirs(home, exist_ok=True)
        token_env = {k: v for k, v in os.environ.items() if k != "RAY_AUTH_TOKEN_PATH"}
        token_env["HOME"] = home
        r = subprocess.run([sys.executable, "-m", "ray.scripts.scripts", "get-auth-token", "--generate"],
                           env=token_env, capture_output=True, text=True, timeout=60)  # fmt: skip
        token = os.path.join(home, ".ray", "auth_token")
        if r.returncode != 0 or not os.path.getsize(token):
            raise RuntimeError(f"ray get-auth-token --generate failed:\n{r.stderr[-2000:]}")
        os.environ["RAY_AUTH_TOKEN_PATH"] = token
        os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
        try:
            self._ray("start", "--head", "--port", str(self.port), "--node-ip-address", "127.0.0.1",
                      "--num-cpus", str(self.cpus), "--temp-dir", self.temp_dir,
                      "--include-dashboard", "false", "--disable-usage-stats")  # fmt: skip
            for _ in range(self.nodes - 1):
                self._ray("start", "--address", self.address, "--node-ip-address", "127.0.0.1",
                          "--num-cpus", str(self.cpus))  # fmt: skip
        except BaseException:
            self.stop()
            raise
        self.pids = _descendants(os.getpid())
        return self

    def stop(self, timeout: float = 15.0) -> List[int]:
        """Stops every process the cluster started, by pid (TERM, then KILL after
        ``timeout`` s), and reaps them. Returns the pids it stopped."""
        pids = sorted(set(self.pids) | set(_descendants(os.getpid())))
        for p in pids:
            try:
                os.kill(p, signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(_alive(p) for p in pids):
            _reap()
            time.sleep(0.1)
        for p in pids:
            if _alive(p):
                try:
                    os.kill(p, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        time.sleep(0.2)
        _reap()
        import shutil

        shutil.rmtree(self.temp_dir, ignore_errors=True)
        return pids

    def __enter__(self) -> "LoopbackCluster":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _reap() -> None:
    while True:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
