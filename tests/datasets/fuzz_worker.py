"""Worker of test_reader_fuzz.py: reads seeded mutations of one RoboMimic file with `RobomimicReader` and prints one
JSON line per mutation: {"i", "kind", "outcome": "error" | "ok" | "bad" | "traceback", "detail"}.

    python fuzz_worker.py BASE.hdf5 SEED FIRST COUNT FOLDER

Mutation i (seeded by [SEED, i]) is, by i % 3: 0 bytes changed anywhere in the file (object headers, heaps,
B-trees, data), 1 bytes changed inside the raw data of the datasets (absurd values, NaN, inf), 2 one demo
attribute replaced by a value of the wrong type or range. "ok" needs finite values everywhere and a warning line
wherever a value lies beyond the plausible range; "bad" says what was missing.
"""

from __future__ import annotations

import json
import sys
import traceback
from pathlib import Path

import h5py
import numpy as np

from lerobot_fork.datasets.adapter_spec import load_adapter_spec
from lerobot_fork.datasets.plausibility import PLAUSIBLE_ABS
from lerobot_fork.datasets.robomimic_reader import RobomimicReader
from lerobot_fork.errors import ForkError

ATTRS = ("num_samples", "model_file", "lerobot_fork_pair_id", "lerobot_fork_role", "lerobot_fork_true_fork",
         "lerobot_fork_command_fork", "lerobot_fork_failure_mode")
VALUES = (3.5, "abc", np.array([1, 2]), -5, -1, 0, 10**9, True, np.float16(3), np.int8(7), "", b"\xff\xfe",
          np.array([], dtype=np.int64), np.uint64(2**63), 1e300, np.nan)


def raw_ranges(path: Path) -> list[tuple[int, int]]:
    """(file offset, bytes) of every contiguous dataset's raw data."""
    ranges = []

    def visit(_, item):
        if isinstance(item, h5py.Dataset) and item.id.get_offset() is not None and item.id.get_storage_size():
            ranges.append((int(item.id.get_offset()), int(item.id.get_storage_size())))

    with h5py.File(path) as f:
        f.visititems(visit)
    return sorted(ranges)


def mutate(base: bytes, ranges, base_path: Path, index: int, seed: int, folder: Path) -> tuple[Path, str]:
    rng = np.random.default_rng([seed, index])
    path = folder / f"mutant_{index}.hdf5"  # a new file each time: HDF5 caches open files by identity
    blob = bytearray(base)
    kind = ("anywhere", "raw data", "attribute")[index % 3]
    if kind == "anywhere":
        for _ in range(int(rng.integers(1, 9))):
            blob[int(rng.integers(len(blob)))] = int(rng.integers(256))
    elif kind == "raw data":
        for _ in range(int(rng.integers(1, 5))):
            start, size = ranges[int(rng.integers(len(ranges)))]
            blob[start + int(rng.integers(size))] = int(rng.integers(256))
    path.write_bytes(bytes(blob))
    if kind == "attribute":
        with h5py.File(path, "r+") as f:
            demo = f[f"data/demo_{int(rng.integers(2))}"]
            demo.attrs[ATTRS[int(rng.integers(len(ATTRS)))]] = VALUES[int(rng.integers(len(VALUES)))]
    return path, kind


def check(path: Path, spec) -> tuple[str, str]:
    try:
        with RobomimicReader(path, spec) as reader:
            episodes = list(reader)
            lines = reader.warnings.lines()
    except ForkError as err:
        return ("error", str(err)) if str(path) in str(err) else ("bad", f"error without the file: {err}")
    except Exception:  # noqa: BLE001 - exactly what must not happen
        return "traceback", traceback.format_exc(limit=-4)
    beyond = any("beyond" in line for line in lines)
    for episode in episodes:
        for key, values in episode.frames.items():
            if values.dtype.kind != "f":
                continue
            if not np.all(np.isfinite(values)):
                return "bad", f"{episode.demo} {key}: non-finite values passed"
            if np.abs(values).max() > PLAUSIBLE_ABS and not beyond:
                return "bad", f"{episode.demo} {key}: |x| {np.abs(values).max():.3g} passed without a warning"
        record = episode.record
        if not np.isfinite(record["return"]) or not np.all(np.isfinite(record["init_state"])):
            return "bad", f"{episode.demo}: non-finite return or initial state"
        for field in ("true_fork", "command_fork"):
            if record.get(field) is not None and not -1 <= record[field] < episode.length:
                return "bad", f"{episode.demo}: {field} {record[field]} outside the episode passed"
        if record.get("pair_id") is not None and record["pair_id"] < 0:
            return "bad", f"{episode.demo}: pair id {record['pair_id']} passed"
    return "ok", "; ".join(lines)


def main(base_path: str, seed: str, first: str, count: str, folder: str) -> None:
    base_path, folder = Path(base_path), Path(folder)
    spec = load_adapter_spec("robomimic_can_paired")
    base, ranges = base_path.read_bytes(), raw_ranges(base_path)
    for index in range(int(first), int(count)):
        path, kind = mutate(base, ranges, base_path, index, int(seed), folder)
        outcome, detail = check(path, spec)
        path.unlink()
        print(json.dumps({"i": index, "kind": kind, "outcome": outcome, "detail": detail[:2000]}), flush=True)


if __name__ == "__main__":
    main(*sys.argv[1:])
