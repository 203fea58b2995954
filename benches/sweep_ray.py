"""Ray's overhead on a sweep: the 20-job needle sweep (benches/sweeps/needle20.toml) on
this machine's process pool (2 workers of 1 rayon thread, and 1 worker of all threads) and
on a Ray cluster of two 1-CPU nodes on loopback, each from an empty output folder; prints
the times, Ray's over the pool's, and whether the records agree bit for bit.

    python benches/sweep_ray.py [REPEATS]

The Ray part re-runs this script inside a network namespace of its own (``unshare -n``),
where loopback is the only interface, so it needs root (or user namespaces).
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
SPEC = os.path.join(HERE, "sweeps", "needle20.toml")


def timed_run(backend: str, folder: str, **kw):
    from skillplan import sweep

    shutil.rmtree(folder, ignore_errors=True)
    t0 = time.perf_counter()
    r = sweep.run(SPEC, backend=backend, output=folder, **kw)
    return time.perf_counter() - t0, r


def ray_part(out_json: str, repeats: int) -> None:
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    from skillplan.sweep._loopback import LoopbackCluster

    folder = tempfile.mkdtemp(prefix="sweep-ray-bench-")
    times, records = [], None
    with LoopbackCluster(folder, nodes=2, cpus=1) as cluster:
        for _ in range(repeats):
            t, r = timed_run("ray", os.path.join(folder, "out"), address=cluster.address)
            times.append(t)
            records = r["records"]
    with open(out_json, "w") as f:
        json.dump({"times": times, "records": records}, f)


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--ray-part":
        ray_part(sys.argv[2], int(sys.argv[3]))
        return
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    sys.path.insert(0, HERE)
    from _machine import machine_line

    from skillplan import sweep

    print(machine_line())
    tmp = tempfile.mkdtemp(prefix="sweep-bench-")
    local2, local1 = [], []
    for _ in range(repeats):
        t, r2 = timed_run("local", os.path.join(tmp, "l2"), workers=2)
        local2.append(t)
        t, r1 = timed_run("local", os.path.join(tmp, "l1"), workers=1)
        local1.append(t)
    out = os.path.join(tmp, "ray.json")
    subprocess.run(["unshare", "-n", sys.executable, os.path.abspath(__file__), "--ray-part", out,
                    str(repeats)], check=True)  # fmt: skip
    with open(out) as f:
        ray = json.load(f)
    same = [sweep.comparable(x) for x in ray["records"]] == [sweep.comparable(x) for x in r2["records"]]
    same_local = [sweep.comparable(x) for x in r1["records"]] == [sweep.comparable(x) for x in r2["records"]]
    med = statistics.median
    print(f"20-job needle sweep (needle20.toml), median of {repeats} runs from an empty folder:")
    print(f"  local, 2 workers x 1 rayon thread: {med(local2):6.2f} s  ({', '.join(f'{t:.2f}' for t in local2)})")
    print(f"  local, 1 worker x {os.cpu_count()} rayon threads: {med(local1):6.2f} s  ({', '.join(f'{t:.2f}' for t in local1)})")
    print(f"  Ray, 2 nodes x 1 CPU on loopback:  {med(ray['times']):6.2f} s  ({', '.join(f'{t:.2f}' for t in ray['times'])})")
    print(f"  Ray / local (2 workers): {med(ray['times']) / med(local2):.2f}x (target <= 1.3x)")
    print(f"  records bit-identical: local 1 vs 2 workers {same_local}, Ray vs local {same}")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
