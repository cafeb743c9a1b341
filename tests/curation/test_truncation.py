"""The truncation table's JSON copy: written a chunk of rows at a time, byte-equal to encoding it whole."""

import io
import json

import numpy as np
import pandas as pd
import pytest

from lerobot_fork.curation.truncation import write_json_records


def _whole(frame: pd.DataFrame) -> str:
    return json.dumps(json.loads(frame.to_json(orient="records")), indent=1)


def _table(n: int) -> pd.DataFrame:
    rng = np.random.default_rng(n)
    frame = pd.DataFrame({
        "episode_index": np.arange(n),
        "pair_id": pd.array([None if k % 5 == 0 else k // 2 for k in range(n)], dtype="Int64"),
        "fork_time": rng.uniform(size=n),
        "fallback": pd.array([None if k % 7 == 0 else bool(k % 2) for k in range(n)], dtype="boolean"),
        "failure_mode": [None if k % 3 else "toss\n\"quoted\"" for k in range(n)],
        "rule": "cop_prefix",
    })
    frame.loc[frame.index[: n // 4], "fork_time"] = np.nan
    return frame


@pytest.mark.parametrize("n", [0, 1, 7, 23])
@pytest.mark.parametrize("chunk", [1, 5, 10_000])
def test_json_records_equal_the_whole_encoding(n, chunk):
    frame = _table(n)
    out = io.StringIO()
    write_json_records(frame, out, chunk=chunk)
    assert out.getvalue() == _whole(frame)
    assert json.loads(out.getvalue()) == json.loads(frame.to_json(orient="records"))


def _row_by_row(records, lengths, pairs, forks, plan, skipped, rule, config_hash) -> pd.DataFrame:
    """The table as a frame of one dict per row, with the table's dtypes (what the columns must equal)."""
    first, of = {}, {}
    for pid, s, f, dist in pairs:
        for ep, role in ((s, "success"), (f, "failure")):
            first.setdefault(ep, (pid, role, dist))
            of.setdefault(ep, []).append(str(pid))
    shared = any(len(v) > 1 for v in of.values())
    rows = []
    for ep in range(len(records)):
        pid, role, dist = first.get(ep, (None, "unpaired", None))
        fork = forks.get(pid)
        split, keep, mult = plan[ep]
        rows.append({"episode_index": ep, "pair_id": pid, "role": role, "split": split, "length": lengths[ep],
                     "tau_s": fork and fork.tau_s, "tau_f": fork and fork.tau_f,
                     "fork_time": fork and fork.tau_f / fork.tf, "keep_len": keep, "multiplicity": mult,
                     "score_max": fork and fork.score_max, "score_median": fork and fork.score_median,
                     "fallback": fork and fork.fallback, **{k: records[ep][k] for k in TRUTH},
                     "init_distance": dist, "rule": rule, "config_hash": config_hash,
                     **({"skip_reason": skipped[pid]} if pid in skipped else {}),
                     **({"pair_ids": ",".join(of.get(ep, []))} if shared else {})})
    frame = pd.DataFrame(rows)
    for col in ("pair_id", "tau_s", "tau_f", "true_fork", "command_fork"):
        frame[col] = frame[col].astype("Int64")
    frame["fallback"] = frame["fallback"].astype("boolean")
    return frame


TRUTH = ("true_fork", "command_fork", "failure_mode")


@pytest.mark.parametrize("case", ["ids", "nearest", "nearest_first_skipped", "sidecar", "none_mined"])
def test_truncation_table_equals_the_row_by_row_frame(case, tmp_path):
    from lerobot_fork.core import apply_rule
    from lerobot_fork.core.forks import ForkSummary
    from lerobot_fork.core.rules import FailureFork
    from lerobot_fork.curation.records import EpisodeRecords
    from lerobot_fork.curation.truncation import keep_plan, truncation_table, write_table

    success = [True, False, True, False, True, False, False, True, False]
    lengths = np.array([60, 50, 61, 52, 63, 54, 40, 66, 45])
    if case.startswith("nearest"):  # success 0 paired with failures 1 and 8
        pairs = [(0, 0, 1, 0.01), (1, 2, 3, 0.02), (2, 4, 5, 0.03), (3, 0, 8, 0.5)]
        skipped = {3: "too short"} if case == "nearest" else {0: "too short"}
    else:
        pairs = [(0, 0, 1, None), (1, 2, 3, None), (2, 4, 5, None), (3, 7, 8, None)]
        skipped = {3: "the failure has 4 frames"} if case != "none_mined" else {}
    train = {p[0] for p in pairs if p[0] not in skipped and p[0] != 2} if case != "none_mined" else set()
    held_out = {p[0] for p in pairs} - train - set(skipped)
    forks = {pid: ForkSummary(pid, int(lengths[s]), int(lengths[f]), 9 + pid, 11 + pid, 12 + pid, pid == 1,
                              2.5 + pid, 0.25 * pid) for pid, s, f, _ in pairs if pid in train}
    rule_pairs = [FailureFork(pid, s, f, int(lengths[s]), int(lengths[f]), forks[pid].keep_len)
                  for pid, s, f, _ in pairs if pid in train]
    curation = apply_rule("cop_prefix", rule_pairs) if rule_pairs else None
    dicts = [{"episode_index": e, "success": s, "pair_id": None, "init_state": [float(e)],
              **({"true_fork": (20 if not s else -1), "failure_mode": "toss" if e == 3 else None}
                 if case == "sidecar" else {})} for e, s in enumerate(success)]
    records = EpisodeRecords.of(dicts)
    if case != "sidecar":
        records.side = None
    table = truncation_table(records, lengths, pairs, forks, curation, held_out, skipped, rule="cop_prefix",
                             config_hash="c0ffee")
    split, keep, mult = keep_plan(records, lengths, pairs, set(forks), curation, held_out, "cop_prefix")
    plan = dict(enumerate(zip(split, keep.tolist(), mult.tolist())))
    expect = _row_by_row([records[k] for k in range(len(records))], lengths.tolist(), pairs, forks, plan, skipped,
                         "cop_prefix", "c0ffee")
    pd.testing.assert_frame_equal(table, expect)
    a, b = write_table(table, tmp_path / "a"), write_table(expect, tmp_path / "b")
    assert all(x.read_bytes() == y.read_bytes() for x, y in zip(a, b))
    assert plan[6] == ("unpaired", 0, 0) and plan[4][0] == "held_out"
    if 1 in forks:
        assert plan[3] == ("train", forks[1].keep_len, 1)
