"""Runs sweeps on a Ray cluster of two nodes on loopback; the Ray test starts it as
``unshare -n python ray_sweep_check.py IN.json OUT.json`` (a network namespace of its own).

IN.json: ``{"folder", "needle": a sweep dict, "square": a sweep dict}``. Brings up lo,
starts the cluster (token authentication on), runs the needle sweep, then the square sweep
while killing the worker of its held job by pid, stops every Ray process by pid and writes
OUT.json: the records of both, the killed pid, the retry's pid, the pids stopped and those
still alive after.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time


def main(inp: str, outp: str) -> int:
    with open(inp) as f:
        cfg = json.load(f)
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    from skillplan import sweep
    from skillplan.sweep._loopback import LoopbackCluster, _alive

    here = os.path.dirname(os.path.abspath(__file__))
    env = {"PYTHONPATH": os.pathsep.join([here, os.environ.get("PYTHONPATH", "")])}
    out = {}
    cluster = LoopbackCluster(cfg["folder"], nodes=2, cpus=1, env=env)
    try:
        cluster.start()
        out["auth_token_path"] = os.environ["RAY_AUTH_TOKEN_PATH"]
        t0 = time.perf_counter()
        r = sweep.run(cfg["needle"], backend="ray", address=cluster.address)
        out["needle_seconds"] = time.perf_counter() - t0
        out["needle"] = r["records"]
        out["needle_ran"] = r["ran"]

        hold = cfg["square"]["fixed"]["hold"]
        result = {}

        def go():
            try:
                result["r"] = sweep.run(cfg["square"], backend="ray", address=cluster.address)
            except BaseException as e:  # reported to the test
                result["error"] = repr(e)

        th = threading.Thread(target=go)
        th.start()
        pid_file = os.path.join(hold, "pid")
        deadline = time.monotonic() + 120
        while not os.path.exists(pid_file) and time.monotonic() < deadline:
            time.sleep(0.05)
        with open(pid_file) as f:
            pid = int(f.read())
        os.kill(pid, 9)
        out["killed"] = pid
        th.join(300)
        out["square_error"] = result.get("error")
        out["square"] = result["r"]["records"] if "r" in result else None
        with open(os.path.join(hold, "retried")) as f:
            out["retried_pids"] = [int(x) for x in f.read().split()]
    finally:
        stopped = cluster.stop()
        out["stopped"] = stopped
        out["alive_after"] = [p for p in stopped if _alive(p)]
        with open(outp, "w") as f:
            json.dump(out, f)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
