"""Where a local curate's resident memory goes: live memory against memory glibc keeps after it is freed, and what
an open Parquet writer holds per row group.

    # a local curate in this process: RSS when the write starts, when it ends (its files closed) and at the end,
    # each before and after malloc_trim (what is left after it is live; the rest was freed and kept by glibc),
    # and the peak RSS of each phase (sampled every 0.1 s)
    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/mem_curate.py curate outputs/bench_scale/synthetic_10000
    # the same, marking the live memory (after gc and malloc_trim) and Arrow's pool as each step of curate
    # returns; --tracemalloc adds Python's traced memory and the 8 allocation sites that grew most since the
    # last mark (numpy arrays included; Arrow's buffers are not Python's: see the pool column)
    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/mem_curate.py phases outputs/bench_scale/synthetic_1000 --tracemalloc
    # opening a source's metadata alone: RSS after it, after malloc_trim (glibc's kept memory let go), after
    # Arrow's pool releases what it keeps (pyarrow's MemoryPool.release_unused), and what the pool still holds
    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/mem_curate.py open outputs/bench_scale/synthetic_100000
    # an open ParquetWriter's memory as it writes a file's rows again in row groups of --rows (lerobot's layouts:
    # meta/episodes 10 episodes a group, data one episode a group)
    .venv/bin/python benchmarks/mem_curate.py writer OUT/meta/episodes/chunk-000/file-000.parquet --rows 10

glibc only (malloc_trim); Linux only (RSS from psutil).
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import shlex
import sys
import tempfile
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import psutil

_LIBC = ctypes.CDLL("libc.so.6")


def _rss() -> float:
    return psutil.Process().memory_info().rss / 1e6


def _live() -> tuple[float, float]:
    """(RSS, RSS after gc and malloc_trim) in MB."""
    before = _rss()
    gc.collect()
    _LIBC.malloc_trim(0)
    return before, _rss()


def curate_memory(source: Path, labels: Path) -> None:
    import lerobot_fork.datasets.lerobot_writer as writer
    from lerobot_fork.curation.curate import CurateConfig, curate

    phase, peak, stop = ["open, scan, mine"], {}, threading.Event()

    def sample():
        while not stop.is_set():
            peak[phase[0]] = max(peak.get(phase[0], 0.0), _rss())
            time.sleep(0.1)

    def mark(name):
        rss, live = _live()
        print(f"{name}: RSS {rss:.0f} MB, live {live:.0f} MB (after malloc_trim)", flush=True)

    real = writer.write_lerobot_dataset

    def write(*args, before_publish=None, **kwargs):
        mark("write starts")
        phase[0] = "write"

        def publish(staging):
            phase[0] = "publish"
            mark("write ends (its files closed)")
            return before_publish(staging)

        return real(*args, before_publish=publish, **kwargs)

    writer.write_lerobot_dataset = write  # curate imports it from the module when it runs
    threading.Thread(target=sample, daemon=True).start()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        curate(f"local/{source.name}", source, "local/out", Path(out) / "out", CurateConfig(labels=str(labels)),
               progress=False, report=False)
        stop.set()
        mark("curate done")
    print(f"wall {time.perf_counter() - start:.0f} s; peak RSS by phase: "
          + ", ".join(f"{k} {v:.0f} MB" for k, v in peak.items()))


# (module, name) of the steps of curate marked by `phases`, in the order they run; curate looks each up when
# it runs (a module attribute or a global of curation.curate), so replacing the attribute wraps the call
STEPS = (("lerobot_fork.datasets.source", "open_source_metadata"), ("lerobot_fork.curation.stream", "scan"),
         ("lerobot_fork.curation.labels", "episode_labels"), ("lerobot_fork.curation.curate", "pair_episodes"),
         ("lerobot_fork.curation.stream", "read_episodes"), ("lerobot_fork.curation.stream", "mine_in_batches"),
         ("lerobot_fork.curation.curate", "truncation_table"))


def phase_memory(source: Path, labels: Path, trace: bool) -> None:
    import importlib
    import tracemalloc

    import pyarrow as pa

    import lerobot_fork.datasets.lerobot_writer as writer
    from lerobot_fork.curation.curate import CurateConfig, curate

    state = {"snapshot": None, "peak": 0.0, "t0": time.perf_counter()}
    stop = threading.Event()

    def sample():
        while not stop.is_set():
            state["peak"] = max(state["peak"], _rss())
            time.sleep(0.1)

    def mark(name):
        rss, live = _live()
        line = (f"{time.perf_counter() - state['t0']:7.1f} s  {name:<22} RSS {rss:6.0f}  live {live:6.0f}  peak so far "
                f"{state['peak']:6.0f}  arrow pool {pa.total_allocated_bytes() / 1e6:6.0f} MB")
        if trace:
            snap = tracemalloc.take_snapshot().filter_traces([tracemalloc.Filter(False, tracemalloc.__file__)])
            line += f"  traced {tracemalloc.get_traced_memory()[0] / 1e6:6.0f} MB"
            print(line, flush=True)
            if state["snapshot"] is not None:
                for stat in snap.compare_to(state["snapshot"], "lineno")[:8]:
                    if abs(stat.size_diff) >= 1e5:
                        print(f"            {stat.size_diff / 1e6:+8.1f} MB {stat.count_diff:+9d} blocks  "
                              f"{stat.traceback[0].filename.split('site-packages/')[-1]}:{stat.traceback[0].lineno}")
            state["snapshot"] = snap
        else:
            print(line, flush=True)

    def wrap(fn, name):
        def step(*args, **kwargs):
            out = fn(*args, **kwargs)
            mark(name)
            return out
        return step

    for module, name in STEPS:
        mod = importlib.import_module(module)
        setattr(mod, name, wrap(getattr(mod, name), name))
    real = writer.write_lerobot_dataset

    def write(*args, before_publish=None, **kwargs):
        mark("write starts")

        def publish(staging):
            mark("write ends")
            return before_publish(staging)

        return real(*args, before_publish=publish, **kwargs)

    writer.write_lerobot_dataset = write
    threading.Thread(target=sample, daemon=True).start()
    if trace:
        tracemalloc.start()
    mark("start")
    with tempfile.TemporaryDirectory() as out:
        curate(f"local/{source.name}", source, "local/out", Path(out) / "out", CurateConfig(labels=str(labels)),
               progress=False, report=False)
        mark("curate done")
    stop.set()


def open_memory(source: Path) -> None:
    import pyarrow as pa

    import lerobot_fork.curation.curate  # noqa: F401 - what curate has imported before it opens the source
    from lerobot_fork.datasets.source import open_source_metadata

    pool = pa.default_memory_pool()
    print(f"before the open: live {_live()[1]:.0f} MB (Arrow's pool: {pool.backend_name})")
    dataset = open_source_metadata(f"local/{source.name}", source, progress=False)
    rss, live = _live()
    pool.release_unused()
    print(f"after it: RSS {rss:.0f} MB, after malloc_trim {live:.0f} MB, after Arrow's release_unused {_rss():.0f} MB; "
          f"Arrow's pool holds {pa.total_allocated_bytes() / 1e6:.0f} MB, meta.episodes "
          f"{dataset.meta.episodes.data.nbytes / 1e6:.0f} MB ({dataset.meta.total_episodes} episodes)")


def writer_memory(path: Path, rows: int) -> None:
    import pyarrow.parquet as pq

    with pq.ParquetFile(path) as handle:
        table, groups = handle.read(), handle.metadata.num_row_groups
    n = -(-table.num_rows // rows)
    print(f"{path}: {table.num_rows} rows, {table.num_columns} columns, {groups} row groups; rewritten in {n} "
          f"groups of {rows}")
    with tempfile.TemporaryDirectory() as tmp:
        out = pq.ParquetWriter(Path(tmp) / "x.parquet", table.schema, compression="snappy", use_dictionary=True)
        out.write_table(table.slice(0, rows))
        base = _live()[1]
        for k in range(1, n):
            out.write_table(table.slice(k * rows, rows))
            if (k + 1) % max(1, n // 4) == 0 or k == n - 1:
                print(f"  {k + 1} groups written: the open writer holds +{_live()[1] - base:.0f} MB", flush=True)
        out.close()
        del out
        print(f"  closed and let go: +{_live()[1] - base:.0f} MB")


def main(argv=None) -> int:
    from lerobot_fork.provenance import code_revision

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    c = sub.add_parser("curate")
    c.add_argument("source", type=Path, help="a LeRobotDataset folder with <name>_labels.parquet beside it")
    ph = sub.add_parser("phases")
    ph.add_argument("source", type=Path, help="a LeRobotDataset folder with <name>_labels.parquet beside it")
    ph.add_argument("--tracemalloc", action="store_true")
    o = sub.add_parser("open")
    o.add_argument("source", type=Path)
    w = sub.add_parser("writer")
    w.add_argument("parquet", type=Path)
    w.add_argument("--rows", type=int, default=10)
    args = ap.parse_args(argv)
    revision = code_revision()
    print(f"$ {shlex.join(['benchmarks/mem_curate.py', *(sys.argv[1:] if argv is None else argv)])}   # "
          f"{datetime.now(UTC):%Y-%m-%dT%H:%M:%SZ}, {revision['git_commit'][:7]}"
          f"{' (dirty)' if revision.get('dirty') else ''}")
    if args.what == "curate":
        curate_memory(args.source, args.source.with_name(f"{args.source.name}_labels.parquet"))
    elif args.what == "open":
        open_memory(args.source)
    elif args.what == "phases":
        phase_memory(args.source, args.source.with_name(f"{args.source.name}_labels.parquet"), args.tracemalloc)
    else:
        writer_memory(args.parquet, args.rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
