"""Running a sweep's jobs: in this process's pool of worker processes, or on a Ray cluster.

Both backends do the same three things: build each distinct recipe once (the skills; see
``_kinds``), run every job that has no record yet with its recipe's payload, and hand each
result to the driver, which alone writes records. A job's own error becomes a failed record;
a worker that dies costs the jobs it was running a retry, up to the sweep's
``max_retries``, after which the job is recorded as failed.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from ._kinds import resolve_kind
from ._records import _finite, machine, now

#: Rayon threads per worker process: the machine's cores shared among the workers.
#: One thread per process is fastest when there are as many workers as cores (the jobs
#: are independent; no thread waits on another).
THREADS_ENV = "RAYON_NUM_THREADS"


def build(kind_ref: str, recipe: Optional[Mapping[str, Any]]) -> Dict[str, Any]:
    """A recipe's payload, or its error: never raises for the build's own failure."""
    if recipe is None:
        return {"payload": None}
    try:
        return {"payload": resolve_kind(kind_ref).build(recipe)}
    except Exception as e:  # recorded on every job that needs it
        return {"error": f"building the skills failed: {type(e).__name__}: {e}"}


def execute(kind_ref: str, params: Mapping[str, Any], built: Mapping[str, Any], backend: str) -> Dict[str, Any]:
    """Runs one job here; a job that raises gives a failed result with its error."""
    started = now()
    t0 = time.perf_counter()
    outcome = None
    timings: Dict[str, Any] = {}
    error = built.get("error")
    tb = None
    if error is None:
        try:
            out, timings = resolve_kind(kind_ref).run(params, built["payload"])
            outcome = _finite(dict(out))
        except Exception as e:
            error = f"{type(e).__name__}: {e}"
            # Apart from the error: it names files of this machine's installation.
            tb = traceback.format_exc(limit=-4)
    return {
        "status": "ok" if error is None else "failed",
        "error": error,
        "traceback": tb,
        "outcome": outcome,
        "timings": _finite(timings),
        "seconds": time.perf_counter() - t0,
        "started": started,
        "finished": now(),
        "machine": machine(backend),
    }


class Plan:
    """The work of one run: per recipe the jobs needing it (``(job, params)``)."""

    def __init__(self, kind, todo: Sequence[Tuple[Any, Dict[str, Any]]]):
        self.recipes: List[Optional[Dict[str, Any]]] = []
        self.jobs: List[List[Tuple[Any, Dict[str, Any]]]] = []
        index: Dict[str, int] = {}
        for job, params in todo:
            c = kind.recipe_key(params)
            if c not in index:
                index[c] = len(self.recipes)
                self.recipes.append(kind.recipe(params))
                self.jobs.append([])
            self.jobs[index[c]].append((job, kind.job_params(params)))


OnResult = Callable[[Any, Dict[str, Any]], None]


def _failed(error: str) -> Dict[str, Any]:
    """The result of a job that could not run to its end."""
    t = now()
    return {"status": "failed", "error": error,
            "outcome": None, "timings": {}, "seconds": 0.0, "started": t, "finished": t,
            "machine": machine("driver")}  # fmt: skip


class _Worker:
    """One worker process (``_worker``) and the two pipes to it."""

    def __init__(self, threads: int):
        import subprocess
        import sys

        import skillplan

        from ._worker import write_message

        task_r, self.tasks = os.pipe()
        self.results, result_w = os.pipe()
        env = dict(os.environ)
        env[THREADS_ENV] = str(threads)
        # The package as this process imports it, installed or not.
        root = os.path.dirname(os.path.dirname(os.path.abspath(skillplan.__file__)))
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
        try:  # what a job prints goes to stderr: the driver's stdout is its own (--json)
            out: Optional[int] = sys.stderr.fileno()
        except (AttributeError, OSError, ValueError):
            out = None
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "skillplan.sweep._worker", str(task_r), str(result_w)],
            pass_fds=(task_r, result_w), env=env, stdin=subprocess.DEVNULL, stdout=out,
        )  # fmt: skip
        os.close(task_r)
        os.close(result_w)
        self.item: Optional[Tuple] = None
        write_message(self.tasks, [p for p in sys.path if p])

    def send(self, item: Tuple, call: Tuple) -> bool:
        """Hands ``call`` to the worker; False if it is dead."""
        from ._worker import write_message

        self.item = item
        try:
            write_message(self.tasks, call)
            return True
        except (BrokenPipeError, OSError):
            return False

    def close(self, kill: bool = False) -> None:
        for fd in (self.tasks, self.results):
            try:
                os.close(fd)
            except OSError:
                pass
        if kill:
            self.proc.kill()
        try:
            self.proc.wait(timeout=10)
        except Exception:
            self.proc.kill()
            self.proc.wait()


def run_local(kind_ref: str, plan: Plan, workers: int, max_retries: int, on_result: OnResult) -> None:
    """Runs the plan on ``workers`` fresh interpreter processes of this machine, each with
    its share of the cores as rayon threads. A worker that dies costs the item it was
    running (a build or a job) a retry on a new worker."""
    import select
    from collections import deque

    from ._worker import read_message

    threads = max(1, (os.cpu_count() or 1) // workers)
    attempts: Dict[Any, int] = {}
    built: Dict[int, Dict[str, Any]] = {}
    # Work items: ("build", recipe index) or ("job", recipe index, job, params).
    queue = deque(("build", i) for i in range(len(plan.recipes)))
    pool: List[_Worker] = []
    busy: Dict[int, _Worker] = {}

    def call(item: Tuple) -> Tuple:
        if item[0] == "build":
            return ("build", (kind_ref, plan.recipes[item[1]]))
        return ("execute", (kind_ref, item[3], built[item[1]], "local"))

    def died(w: _Worker) -> None:
        item = w.item
        w.close(kill=True)
        pool.remove(w)
        key = ("build", item[1]) if item[0] == "build" else item[2].id
        attempts[key] = attempts.get(key, 1) + 1
        if attempts[key] <= max_retries + 1:
            queue.appendleft(item)
        elif item[0] == "build":
            built[item[1]] = {"error": f"the worker building the skills died ({attempts[key] - 1} attempts)"}
            queue.extend(("job", item[1], j, p) for j, p in plan.jobs[item[1]])
        else:
            on_result(item[2], _failed(f"the worker running it died ({attempts[key] - 1} attempts)"))

    try:
        while queue or busy:
            while queue and len(busy) < workers:
                idle = [w for w in pool if w.item is None]
                w = idle[0] if idle else _Worker(threads)
                if not idle:
                    pool.append(w)
                item = queue.popleft()
                if w.send(item, call(item)):
                    busy[w.results] = w
                else:
                    died(w)
            ready, _, _ = select.select(list(busy), [], [])
            for fd in ready:
                w = busy.pop(fd)
                try:
                    result = read_message(fd)
                except (EOFError, OSError):
                    died(w)
                    continue
                item, w.item = w.item, None
                if item[0] == "build":
                    built[item[1]] = result
                    queue.extend(("job", item[1], j, p) for j, p in plan.jobs[item[1]])
                else:
                    on_result(item[2], result)
    finally:
        for w in pool:
            w.close(kill=w.item is not None)


def check_address(address: str) -> None:
    """Refuses an address nothing listens on before Ray is asked (Ray would wait)."""
    if address in ("auto", "local"):
        return
    host, sep, port = address.rpartition(":")
    if host.startswith("ray://"):
        host = host[len("ray://"):]
    if not sep or not port.isdigit() or not host:
        raise ValueError(f"--ray {address}: expected auto or HOST:PORT of a Ray head (its GCS port, 6379)")
    try:
        with socket.create_connection((host, int(port)), timeout=5.0):
            pass
    except OSError as e:
        raise ConnectionError(f"--ray {address}: no Ray head answers there ({e.strerror or e})") from None


def run_ray(kind_ref: str, plan: Plan, address: Optional[str], resources: Mapping[str, Any],
            max_retries: int, on_result: OnResult, max_in_flight: Optional[int] = None) -> None:  # fmt: skip
    """Runs the plan on a Ray cluster: one task per recipe (its payload stays in the object
    store, fetched once per node) and one task per job, each declaring ``resources``. The
    address is probed by :func:`check_address` before (``run`` does it first)."""
    try:
        import ray
    except ImportError:
        raise ImportError("the Ray backend needs ray: pip install 'skillplan[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        try:
            ray.init(address=address, logging_level="ERROR", log_to_driver=False)
        except ConnectionError as e:
            raise ConnectionError(f"--ray {address}: {e}") from None
    pending: Dict[Any, Any] = {}
    refs: List[Any] = []
    try:
        num_cpus = float(resources.get("num_cpus", 1))
        opts: Dict[str, Any] = {"num_cpus": num_cpus, "max_retries": max_retries,
                                "retry_exceptions": False}  # fmt: skip
        if "memory" in resources:
            opts["memory"] = int(resources["memory"])
        env = {"env_vars": {THREADS_ENV: str(max(1, int(num_cpus)))}}
        build_task = ray.remote(build).options(runtime_env=env, **opts)
        job_task = ray.remote(execute).options(runtime_env=env, **opts)
        refs = [build_task.remote(kind_ref, r) for r in plan.recipes]
        items = [(i, job, params) for i in range(len(plan.recipes)) for job, params in plan.jobs[i]]
        limit = max_in_flight or len(items)
        nxt = 0
        while nxt < len(items) or pending:
            while nxt < len(items) and len(pending) < limit:
                i, job, params = items[nxt]
                pending[job_task.remote(kind_ref, params, refs[i], "ray")] = job
                nxt += 1
            ready, _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(ready[0])
            try:
                result = ray.get(ready[0])
            except ray.exceptions.RayTaskError as e:  # not the job's own error: execute keeps those
                result = _failed(f"its task failed on Ray: {' '.join(str(e).split())[:2000]}")
            except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                    ray.exceptions.ObjectLostError) as e:  # fmt: skip
                result = _failed(f"the worker running it died ({max_retries + 1} attempts): {type(e).__name__}")
            on_result(job, result)
    except BaseException:
        # Ctrl-C or an error of the driver: the cluster stops the jobs it would still run.
        for ref in list(pending) + refs:
            try:
                ray.cancel(ref, force=True)
            except Exception:
                pass
        raise
    finally:
        if started_here:
            ray.shutdown()
