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
