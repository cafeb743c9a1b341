"""Seeded fuzz of the RoboMimic reader: a few hundred mutations of one small file (bytes anywhere, bytes in the raw
data, attributes of the wrong type or range). Every outcome must be the project's error naming the file, or
episodes whose values are finite and, beyond the plausible range, warned about (fuzz_worker.py says how each
mutation is made and checked).

libhdf5 itself may crash or loop on some corrupt metadata (seen here about once in a thousand byte-flipped files,
never twice on one file in a fresh process): that happens in C, below anything a Python reader can catch. The
worker runs in a subprocess; a mutation that kills it or stalls it is recorded and the worker restarted after it.
Such mutations are tolerated up to 1 % and listed on failure; any Python traceback fails the test.
"""

import collections
import json
import selectors
import subprocess
import sys
from pathlib import Path

import numpy as np

from lerobot_fork.datasets.synthetic_robomimic import build_demos, write_robomimic

WORKER = Path(__file__).with_name("fuzz_worker.py")
SEED, MUTATIONS, STALL_S = 17, 300, 30


def _base_file(path: Path) -> Path:
    demos = build_demos(1, lengths=[26, 24])
    for k, demo in enumerate(demos.values()):
        demo["attrs"].update(lerobot_fork_pair_id=np.int64(0), lerobot_fork_role=("success", "failure")[k],
                             lerobot_fork_true_fork=np.int64((-1, 11)[k]), lerobot_fork_command_fork=np.int64((-1, 11)[k]),
                             lerobot_fork_failure_mode=("", "toss")[k])
    return write_robomimic(path, demos)


def _run(base: Path, folder: Path) -> tuple[dict, list]:
    results, lost, first = {}, [], 0
    while first < MUTATIONS:
        proc = subprocess.Popen([sys.executable, str(WORKER), str(base), str(SEED), str(first), str(MUTATIONS),
                                 str(folder)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        selector = selectors.DefaultSelector()
        selector.register(proc.stdout, selectors.EVENT_READ)
        while True:
            if not selector.select(timeout=STALL_S):
                proc.kill()
                break
            line = proc.stdout.readline()
            if not line:
                break
            row = json.loads(line)
            results[row["i"]] = row
        code = proc.wait()
        selector.close()
        done = max((i for i in results if i >= first), default=first - 1)
        if code == 0 and done == MUTATIONS - 1:
            break
        lost.append((done + 1, "stalled" if code in (-9,) else f"exit {code}"))  # libhdf5 died on this one
        first = done + 2
    return results, lost


def test_fuzzed_files_give_the_projects_error_or_plausible_episodes(tmp_path):
    base = _base_file(tmp_path / "base.hdf5")
    folder = tmp_path / "mutants"
    folder.mkdir()
    results, lost = _run(base, folder)

    tracebacks = [r for r in results.values() if r["outcome"] == "traceback"]
    bad = [r for r in results.values() if r["outcome"] == "bad"]
    assert not tracebacks, tracebacks[:3]
    assert not bad, bad[:5]
    assert len(results) + len(lost) == MUTATIONS
    assert len(lost) <= MUTATIONS // 100, lost
    outcomes = collections.Counter((r["kind"], r["outcome"]) for r in results.values())
    for kind in ("anywhere", "raw data", "attribute"):  # each kind reached both ends
        assert outcomes[(kind, "error")] > 0 and outcomes[(kind, "ok")] > 0, outcomes
    warned = [r for r in results.values() if r["outcome"] == "ok" and "beyond" in r["detail"]]
    assert warned, outcomes  # flipped bytes gave finite absurd values somewhere, and they were reported
