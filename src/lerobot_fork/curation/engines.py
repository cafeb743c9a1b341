"""Where curate's per-episode and per-pair work runs: in this process (`local`), or on Ray Data (`ray`).

An engine maps a job over items and yields the results in item order. Each job is `fn(context, item)`; the
context (the source's metadata and reader, the column roles, the config) is built once per worker by a
picklable factory, so workers open the dataset themselves and nothing large travels with the items. On Ray
the items go through `ray.data.from_items(...).map_batches(<callable class>, concurrency=workers)`: an actor
pool whose actors each build the context once; Ray Data restarts an actor that dies and runs its items again
(each job's output is written whole or not at all, so a rerun replaces it). The source must be reachable at
the same path from every Ray node (one machine, or a shared file system).
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Iterable, Iterator

import numpy as np

from lerobot_fork.errors import ForkError

ENGINES = ("local", "ray")


class LocalEngine:
    name = "local"
    workers = 1

    def imap(self, factory: Callable, fn: Callable, items: Iterable, *, desc: str = "") -> Iterator:
        context = factory()
        for item in items:
            yield fn(context, item)


class RayEngine:
    """Ray Data on the cluster at `address` (None: a local one started here, or the one already
    initialized); `workers` actors per map (None: the cluster's CPUs)."""

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None):
        try:
            import ray
            import ray.data
        except ImportError as err:
            raise ForkError("--engine ray needs Ray Data: pip install 'lerobot-fork[ray]' "
                            f"(ray[data]>=2.57; {err})", key="engine") from None
        if not ray.is_initialized():
            ray.init(address=address, log_to_driver=False, include_dashboard=False,
                     **({} if address else {"num_cpus": workers}))
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(1, min(int(workers or cpus), cpus))

    def imap(self, factory: Callable, fn: Callable, items: Iterable, *, desc: str = "") -> Iterator:
        import ray.data

        items = list(items)
        if not items:
            return
        context = ray.data.DataContext.get_current()
        context.execution_options.preserve_order = True
        rows = [{"k": k, "item": pickle.dumps(x)} for k, x in enumerate(items)]
        ds = ray.data.from_items(rows, override_num_blocks=len(rows))
        out = ds.map_batches(_Apply, fn_constructor_args=(factory, fn), batch_size=1, batch_format="numpy",
                             concurrency=min(self.workers, len(rows)), num_cpus=1)
        expected = 0
        for row in out.iter_rows():
            if int(row["k"]) != expected:
                raise ForkError(f"Ray returned item {int(row['k'])} where {expected} was due ({desc})")
            expected += 1
            yield pickle.loads(row["result"])
        if expected != len(rows):
            raise ForkError(f"Ray returned {expected} of {len(rows)} results ({desc})")


class _Apply:
    """The actor of a Ray map: builds the context once, then runs `fn` on each item of its batches."""

    def __init__(self, factory, fn):
        self.context, self.fn = factory(), fn

    def __call__(self, batch: dict) -> dict:
        results = [pickle.dumps(self.fn(self.context, pickle.loads(item))) for item in batch["item"]]
        return {"k": np.asarray(batch["k"]), "result": np.array(results, dtype=object)}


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
