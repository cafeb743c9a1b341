"""Benchmark: `lerobot-fork curate` at scale, local engine vs Ray Data, against a pass that only reads and writes.

Writes (once, kept in --workdir) --pairs synthetic Can-sized pairs (23-D state, 7-D action, 90-150 frames;
datasets.synthetic_pairs, generated arrays, no simulation) as a LeRobotDataset, then runs each engine in its
own subprocess on it and samples the resident memory of that process and all its descendants (Ray's driver,
raylet, GCS and workers included; shared pages count once per process) every 0.2 s:
    copy     read every episode (EpisodeReader) and write it unchanged (the sequential writer): I/O alone
    local    `lerobot-fork curate` (engine local)
    rayN     `lerobot-fork curate --engine ray --workers N` (a local Ray cluster started by the run)
and checks that every curate run wrote the same truncation table (bytes) and the same frames.
Each run appends a record (wall s, peak MB, code revision, CPU, boot id, date) to --record (JSON lines); --table
rebuilds the markdown tables from the records, one per machine (boot id): wall times compare only within one.

    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_scale.py --pairs 10000 --engines copy local ray1 ray2
    HF_HUB_OFFLINE=1 .venv/bin/python benchmarks/bench_scale.py --pairs 1000 --engines local   # memory slope
    .venv/bin/python benchmarks/bench_scale.py --table benchmarks/results/bench_scale.jsonl
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import subprocess
import statistics
import sys
import threading
import time
from pathlib import Path

RECORD = Path("benchmarks/results/bench_scale.jsonl")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pairs", type=int, nargs="+", default=[10000])
    parser.add_argument("--engines", nargs="+", default=["copy", "local", "ray1", "ray2"])
    parser.add_argument("--workdir", type=Path, default=Path("outputs/bench_scale"))
    parser.add_argument("--record", type=Path, default=RECORD)
    parser.add_argument("--table", type=Path, default=None, help="only print the table of these records")
    parser.add_argument("--copy-only", nargs=2, metavar=("SOURCE", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.copy_only:
        return _copy(Path(args.copy_only[0]), Path(args.copy_only[1]))
    if args.table:
        print(table([json.loads(line) for line in args.table.read_text().splitlines() if line.strip()],
                    str(args.table)))
        return 0
    provenance = _provenance()  # before the first record is appended (the record file is in the repository)
    for pairs in args.pairs:
        source = _source(args.workdir, pairs)
        digests = {}
        for engine in args.engines:
            out = args.workdir / f"out_{pairs}_{engine}"
            load = round(os.getloadavg()[0], 2)  # > 0.5: something else ran, the wall time is not comparable
            wall, peak, memory = _run(_command(engine, source, out), args.workdir / f"{pairs}_{engine}.log")
            record = {"pairs": pairs, "engine": engine, "wall_s": round(wall, 2), "peak_mb": round(peak, 1),
                      **memory, "frames_in": _frames(source), "load_before": load, **provenance}
            if engine != "copy":
                digests[engine] = _digest(out)
                record["table_sha256"], record["frames_sha256"] = digests[engine]
            print(json.dumps(record))
            args.record.parent.mkdir(parents=True, exist_ok=True)
            with args.record.open("a") as f:
                f.write(json.dumps(record) + "\n")
        if len(set(digests.values())) > 1:
            print(f"engines disagree at {pairs} pairs: {digests}", file=sys.stderr)
            return 1
    return 0


def _source(workdir: Path, pairs: int) -> Path:
    from lerobot_fork.datasets.synthetic_pairs import write_synthetic_pairs

    root = workdir / f"synthetic_{pairs}"
    if not (root / "meta" / "info.json").is_file():
        t0 = time.perf_counter()
        write_synthetic_pairs(root, f"local/synthetic_{pairs}", pairs=pairs, seed=0, overwrite=True)
        print(f"wrote {pairs} synthetic pairs in {time.perf_counter() - t0:.0f} s: {root}", file=sys.stderr)
    return root


def _command(engine: str, source: Path, out: Path) -> list[str]:
    if engine == "copy":
        return [sys.executable, __file__, "--copy-only", str(source), str(out)]
    exe = Path(sys.executable).with_name("lerobot-fork")
    cmd = [str(exe), "curate", "--repo-id", f"local/{source.name}", "--root", str(source), "--output-repo-id",
           f"local/{out.name}", "--output-root", str(out), "--labels", str(source.with_name(f"{source.name}_labels.parquet")),
           "--overwrite", "--no-report"]
    if engine.startswith("ray"):
        cmd += ["--engine", "ray", "--workers", engine.removeprefix("ray") or "2"]
    elif engine != "local":
        raise SystemExit(f"unknown engine {engine!r}: copy, local, ray1, ray2, ...")
    return cmd


def _run(cmd: list[str], log: Path) -> tuple[float, float, dict]:
    """Run `cmd`, sampling the RSS of its process tree every 0.2 s; (wall s, peak MB, where memory went: the
    peak's time and phase, and the largest RSS seen in each phase). The phase is the label of the progress line
    the run printed last ("scan", "mine", "write", ...). The trace (s, MB, phase; one line a second) goes to
    `log` with the suffix .rss.tsv."""
    import psutil

    env = {**os.environ, "HF_HUB_OFFLINE": "1", "RAY_worker_niceness": "0"}
    peak, trace, by_phase = [0, 0.0, "start"], [], {}
    with log.open("w") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env)
        stop = threading.Event()

        def sample():
            root = psutil.Process(proc.pid)
            n = 0
            while not stop.is_set():
                try:
                    procs = [root, *root.children(recursive=True)]
                    total = 0
                    for p in procs:
                        try:
                            total += p.memory_info().rss
                        except psutil.Error:
                            pass
                    phase = _phase(log)
                    by_phase[phase] = max(by_phase.get(phase, 0), total)
                    if total > peak[0]:
                        peak[:] = [total, time.perf_counter() - t0, phase]
                    if n % 5 == 0:
                        trace.append(f"{time.perf_counter() - t0:.1f}\t{total / 2**20:.0f}\t{phase}")
                    n += 1
                except psutil.Error:
                    pass
                stop.wait(0.2)

        thread = threading.Thread(target=sample, daemon=True)
        thread.start()
        code = proc.wait()
        wall = time.perf_counter() - t0
        stop.set()
        thread.join()
    log.with_suffix(".rss.tsv").write_text("s\tMB\tphase\n" + "\n".join(trace) + "\n")
    if code != 0:
        raise SystemExit(f"{' '.join(cmd[:3])} ... failed ({code}); see {log}")
    memory = {"peak_at_s": round(peak[1], 1), "peak_phase": peak[2],
              "peak_mb_by_phase": {k: round(v / 2**20) for k, v in by_phase.items()}}
    return wall, peak[0] / 2**20, memory


def _phase(log: Path) -> str:
    """The label of the last line the run printed ("scan: 40%|..." -> "scan"); "start" before any."""
    try:
        with log.open("rb") as f:
            f.seek(max(f.seek(0, 2) - 400, 0))
            tail = f.read().decode("utf-8", "replace")
    except OSError:
        return "start"
    lines = [line.strip() for line in tail.replace("\r", "\n").split("\n") if line.strip()]
    match = re.match(r"([A-Za-z][\w .-]{0,30}?):", lines[-1]) if lines else None
    return match.group(1) if match else "start"


def _copy(source: Path, out: Path) -> int:
    """Read every episode of `source` and write it unchanged with the sequential writer."""
    from lerobot.utils.constants import DEFAULT_FEATURES

    from lerobot_fork.curation.stream import episode_frames
    from lerobot_fork.datasets.lerobot_writer import write_lerobot_dataset
    from lerobot_fork.datasets.source import open_source_metadata

    dataset = open_source_metadata(f"local/{source.name}", source, progress=False)
    features = {k: v for k, v in dataset.meta.features.items() if k not in DEFAULT_FEATURES}
    lengths = dataset.meta.episodes["length"]

    class Episodes:
        def __len__(self):
            return len(lengths)

        def __iter__(self):
            return (episode_frames(dataset, ep, int(n), features) for ep, n in enumerate(lengths))

    write_lerobot_dataset(out, f"local/{out.name}", dataset.meta.fps, features, Episodes(), overwrite=True)
    return 0


def _digest(out: Path) -> tuple[str, str]:
    """sha256 of the truncation table file, and of every frame column over the data files in order (one hash per
    column, so the split into files does not matter)."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = hashlib.sha256((out / "meta" / "lerobot_fork_truncation.parquet").read_bytes()).hexdigest()
    columns: dict = {}
    for path in sorted((out / "data").glob("*/*.parquet")):
        data = pq.read_table(path)
        for name in data.schema.names:
            column = data.column(name).combine_chunks()
            while pa.types.is_fixed_size_list(column.type):
                column = column.flatten()
            columns.setdefault(name, hashlib.sha256()).update(np.asarray(column.to_numpy(zero_copy_only=False)).tobytes())
    frames = hashlib.sha256("".join(f"{k}:{h.hexdigest()}" for k, h in sorted(columns.items())).encode())
    return table, frames.hexdigest()


def _frames(source: Path) -> int:
    return int(json.loads((source / "meta" / "info.json").read_text())["total_frames"])


def _provenance() -> dict:
    import importlib.metadata

    from lerobot_fork.provenance import code_revision, environment

    try:
        ray = importlib.metadata.version("ray")
    except importlib.metadata.PackageNotFoundError:
        ray = None
    try:  # one boot, one machine: wall times compare only within it (these shared machines differ in speed)
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        boot = None
    return {"code_revision": code_revision(), "cpu": environment().get("cpu"), "cores": os.cpu_count(), "ray": ray,
            "boot_id": boot, "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def table(records: list[dict], name: str = "benchmarks/results/bench_scale.jsonl") -> str:
    """Markdown: per machine (boot) and (pairs, engine, code revision) the latest record, with the ratios the
    issue asks for."""
    machines: dict = {}
    for r in records:
        machines.setdefault(r.get("boot_id"), []).append(r)
    lines = [f"# bench_scale: curate at scale (generated by `benchmarks/bench_scale.py --table {name}`)", "",
             ("Per machine and (pairs, engine, code revision): the median wall time of its runs and their range "
              "(a run varies by 10-20 % from the next on these machines), and the latest run's memory; ratios "
              "between medians of one machine (one boot: these shared machines differ in speed) and one code "
              "revision only; a ratio marked * compares the latest run with the other engine's run in the same "
              "command (adjacent in time: a machine's speed can change within an hour). peak MB: the resident memory of the run's whole process tree (Ray's processes "
              "included), sampled every 0.2 s. load before: the 1-minute load average when the run started "
              "(the latest run's); above about 0.5 something else was running or had just stopped.")]
    for boot, group in machines.items():
        dates = [r["date"] for r in group if r.get("date")]
        lines += ["", f"## Machine boot {boot[:8]}, from {min(dates)}" if boot and dates else
                  "## Records without a boot id (one machine per records file)", ""]
        lines += _machine_table(group)
    return "\n".join(lines)


def _machine_table(records: list[dict]) -> list[str]:
    """Per (pairs, engine, code revision): the median wall time of its runs (their range where there are several:
    these machines vary from run to run by 10-20 %) and the latest run's memory; ratios between the medians of
    one revision only."""
    runs, latest = {}, {}
    for r in records:
        key = (r["pairs"], r["engine"], _revision(r["code_revision"]))
        runs.setdefault(key, []).append(r["wall_s"])
        latest[key] = r
    wall = {key: statistics.median(values) for key, values in runs.items()}
    command = {(r["pairs"], r["engine"], _revision(r["code_revision"]), r.get("date")): r["wall_s"] for r in records}
    lines = ["| pairs | engine | frames in | runs | wall s (median) | range s | peak MB | peak in | vs local | vs copy "
             "| load before | code |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for key, r in sorted(latest.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[1].get("date", ""))):
        pairs, engine, rev = key
        vs_local = _ratio(command, wall, key, r, "local", inverse=True) if engine != "local" else ""
        vs_copy = _ratio(command, wall, key, r, "copy") if engine != "copy" else ""
        spread = f"{min(runs[key]):.1f}-{max(runs[key]):.1f}" if len(runs[key]) > 1 else ""
        lines.append(f"| {pairs} | {engine} | {r['frames_in']} | {len(runs[key])} | {wall[key]:.1f} | {spread} | "
                     f"{r['peak_mb']:.0f} | {_peak_in(r)} | {vs_local} | {vs_copy} | {r.get('load_before', '')} | "
                     f"{rev} |")
    slopes = []
    for engine, rev in sorted({(e, v) for _, e, v in latest}):
        runs = sorted((p, r) for (p, e, v), r in latest.items() if (e, v) == (engine, rev))
        (p0, r0), (p1, r1) = runs[0], runs[-1]
        if p1 > p0:
            slopes.append(f"| {engine} | {rev} | {p0} -> {p1} | "
                          f"{(r1['peak_mb'] - r0['peak_mb']) / (p1 - p0) * 1000:.0f} | "
                          f"{wall[(p1, engine, rev)] / wall[(p0, engine, rev)] / (p1 / p0):.2f} |")
    if slopes:
        lines += ["", ("Growth between the smallest and the largest size of one engine and code revision: peak MB per "
                       "1,000 more pairs, and wall time per pair at the largest size relative to the smallest."), "",
                  "| engine | code | pairs | peak MB per 1k pairs | wall per pair, large / small |",
                  "|---|---|---|---|---|", *slopes]
    return lines


def _ratio(command: dict, wall: dict, key: tuple, record: dict, other: str, inverse: bool = False) -> str:
    """This row against engine `other` at the same pairs and revision: the latest run against the `other` run
    of the same command (one invocation: adjacent in time; "*"), else the two medians."""
    pairs, _, rev = key
    same = command.get((pairs, other, rev, record.get("date")))
    mine, theirs = (record["wall_s"], same) if same else (wall[key], wall.get((pairs, other, rev)))
    if not theirs:
        return ""
    return (f"{theirs / mine:.2f}x" if inverse else f"{mine / theirs:.2f}") + ("*" if same else "")


def _peak_in(record: dict) -> str:
    """"mine at 812 s" where the record has the peak's phase (records from before 2026-12-20 evening do not)."""
    return f"{record['peak_phase']} at {record['peak_at_s']:.0f} s" if "peak_phase" in record else ""


def _revision(rev) -> str:
    if isinstance(rev, dict):
        return rev.get("git_commit", "")[:10] + (" (dirty)" if rev.get("dirty") else "")
    return str(rev)[:10]


if __name__ == "__main__":
    sys.exit(main())
