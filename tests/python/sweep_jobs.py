"""Job kinds of the sweep tests: a function whose outcome is known in closed form, one that
raises on request, and one that holds its first attempt until the test kills its worker."""

from __future__ import annotations

import os
import time

from skillplan.sweep import job_kind


@job_kind(
    params={"x": 0, "fail_on": None, "hold": None, "sleep": 0.0},
    rates=[("even", "even", "one")],
)
def square(job):
    """``x * x``; raises for ``x == fail_on``; with ``hold`` (a folder) and ``x == 0`` the
    first attempt writes its pid to ``hold/pid`` and waits to be killed, the next returns."""
    x = job["x"]
    if job["fail_on"] is not None and x == job["fail_on"]:
        raise RuntimeError(f"x = {x} fails on purpose")
    hold = job["hold"]
    if hold is not None and x == 0:
        pid_file = os.path.join(hold, "pid")
        if not os.path.exists(pid_file):
            tmp = pid_file + ".tmp"
            with open(tmp, "w") as f:
                f.write(str(os.getpid()))
            os.replace(tmp, pid_file)
            time.sleep(120)
            raise RuntimeError("the held attempt was not killed")
        with open(os.path.join(hold, "retried"), "a") as f:
            f.write(f"{os.getpid()}\n")
    if job["sleep"]:
        time.sleep(job["sleep"])
    print(f"square of {x}")  # a job that prints: never into the driver's stdout
    return {"x": x, "square": x * x, "even": int(x % 2 == 0), "one": 1,
            "timings": {"slept": job["sleep"]}}


def free(job):
    """No declared parameters: any key is taken."""
    return {"keys": sorted(job)}
