"""Where curate's per-episode and per-pair work runs: in this process (`local`), or on a Ray cluster (`ray`).

An engine maps a job over items and yields the results in item order. Each job is `fn(context, item)`; the
context (the source's metadata and reader, the column roles, the config) is built once per worker by a
picklable factory, so workers open the dataset themselves and nothing large travels with the items.

On Ray the workers are one pool of actors (`CurateWorker`, one CPU each), started with the engine (so that
their imports, about 7 s a process, overlap the driver opening the dataset), that lives across curate's passes:
scan, mine and write depend on each other (pairing needs every first frame, the rules every fork), so they
cannot be one streaming Ray Data pipeline, and a Ray Data map per pass starts a fresh actor pool each time,
every actor importing lerobot and opening the source again (measured at 10k pairs: 125 s of 293 s outside
the passes' work). The items are job descriptions (a range of episodes, a batch of pairs), not data blocks:
each worker reads its episodes' row groups itself. Each job names its factory (`key`), and an actor builds its
context when that differs from the one it holds, so a pass with a new factory reuses the running processes. An
actor that dies is restarted by Ray (its context built again on its next job) and its job run again; each
job's output is written whole or not at all, so a rerun replaces it. The
source must be reachable at the same path from every Ray node (one machine, or a shared file system).
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Iterable, Iterator

from lerobot_fork.errors import ForkError

ENGINES = ("local", "ray")
QUEUED = 2  # jobs waiting on or running in each Ray actor
STOP_WAIT_S = 30  # how long a failed pass waits for its killed actors' jobs to end


class _Engine:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        pass


class LocalEngine(_Engine):
    name = "local"
    workers = 1

    def imap(self, factory: Callable, fn: Callable, items: Iterable, *, desc: str = "", gpus: float = 0) -> Iterator:
        context = factory()
        for item in items:
            yield fn(context, item)

    def put(self, value):
        return value


class RayEngine(_Engine):
    """The Ray cluster at `address` (None: a local one started here, or the one already initialized) with
    `workers` actors (None: the cluster's CPUs), started here and kept until `close`."""

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None):
        try:
            import ray
        except ImportError as err:
            raise ForkError("--engine ray needs Ray: pip install 'lerobot-fork[ray]' "
                            f"(ray[data]>=2.57; {err})", key="engine") from None
        if not ray.is_initialized():
            ray.init(address=address, log_to_driver=False, include_dashboard=False,
                     **({} if address else {"num_cpus": workers}))
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(1, min(int(workers or cpus), cpus))
        self._actors, self._gpus, self._objects = [], None, []
        self._pool(0)  # started now, imports running while the driver goes on

    def imap(self, factory: Callable, fn: Callable, items: Iterable, *, desc: str = "", gpus: float = 0) -> Iterator:
        """fn(context, item) per item on the pool's actors, in item order; gpus: GPUs per actor (then as many
        actors as the cluster's GPUs allow, at most `workers`)."""
        import ray

        items = list(items)
        if not items:
            return
        actors = self._pool(gpus)
        key = factory.key() if hasattr(factory, "key") else pickle.dumps(factory)
        # Each actor holds QUEUED jobs, so that it starts the next one while the driver takes the last one's
        # result (Ray's ActorPool gives an actor its next job only once its result is taken in order: a wait
        # per job, and an actor that finishes ahead sits idle until the ones before it are taken). Results that
        # come ahead of order wait here, at most `window` jobs beyond the one due.
        free = [actor for _ in range(QUEUED) for actor in actors]
        window, running, ready, due, sent = 2 * len(free), {}, {}, 0, 0
        try:
            while due < len(items):
                while free and sent < len(items) and sent - due < window:
                    actor = free.pop(0)
                    running[actor.run.remote(factory, key, fn, items[sent])] = (sent, actor)
                    sent += 1
                if due in ready:
                    yield ready.pop(due)
                    due += 1
                    continue
                done, _ = ray.wait(list(running), num_returns=1)
                for ref in done:
                    k, actor = running.pop(ref)
                    ready[k] = ray.get(ref)  # a job's error is raised here, as Ray raised it in the actor
                    free.append(actor)
        except BaseException:  # a job failed, or the caller stopped: no job may go on writing after this
            if running:
                self._stop_actors()  # (started again on the next pass)
                ray.wait(list(running), num_returns=len(running), timeout=STOP_WAIT_S)  # until they are gone
            raise

    def put(self, value):
        """`value` in the cluster's object store, for a factory to `ray.get` on each worker (kept until close)."""
        import ray

        ref = ray.put(value)
        self._objects.append(ref)
        return ref

    def _pool(self, gpus: float = 0) -> list:
        """The actors, with `gpus` GPUs each (a pool with another number is stopped first: its CPUs are needed)."""
        import ray

        if gpus != self._gpus:
            self._stop_actors()
            n = self.workers
            if gpus:
                have = ray.cluster_resources().get("GPU", 0)
                if have < gpus:
                    raise ForkError(f"the Ray cluster has {have:g} GPUs; this pass asks for {gpus:g} per worker "
                                    "(--device cuda): add GPU nodes or use --device cpu", key="device")
                n = min(n, int(have // gpus))
            worker = ray.remote(num_cpus=1, num_gpus=gpus, max_restarts=-1, max_task_retries=-1)(CurateWorker)
            self._actors, self._gpus = [worker.remote() for _ in range(n)], gpus
        return self._actors

    def _stop_actors(self) -> None:
        import ray

        for actor in self._actors:
            ray.kill(actor, no_restart=True)
        self._actors, self._gpus = [], None

    def close(self) -> None:
        self._stop_actors()
        self._objects.clear()


WORKER_IMPORTS = ("lerobot_fork.curation.stream", "lerobot_fork.datasets.parallel_writer",
                  "lerobot_fork.datasets.source")  # what every pass's jobs import (lerobot, pyarrow, numpy)


class CurateWorker:
    """A Ray actor: imports what the jobs need when it starts, builds a job's context from its factory when the
    factory differs from the last one's (`key`; after a restart: on its next job), and runs jobs on it."""

    def __init__(self):
        import importlib

        for name in WORKER_IMPORTS:
            importlib.import_module(name)
        self.key, self.context = None, None

    def run(self, factory, key, fn, item):
        if key != self.key:
            self.key, self.context = None, None  # the old context freed before the new one is built
            self.context, self.key = factory(), key
        return fn(self.context, item)


def make_engine(name: str, address: str | None = None, workers: int | None = None):
    if name == "local":
        if address is not None or workers is not None:
            raise ForkError(f"--{'ray-address' if address is not None else 'workers'} needs --engine ray",
                            key="engine")
        return LocalEngine()
    if name == "ray":
        return RayEngine(address, workers)
    raise ForkError(f"engine must be one of {ENGINES}, got {name!r}", key="engine")


def chunks(n: int, size: int) -> list[range]:
    """range(n) cut into consecutive ranges of at most `size`."""
    return [range(a, min(a + size, n)) for a in range(0, n, max(1, int(size)))]
