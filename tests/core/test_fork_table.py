"""ForkTable: the fork summaries of many pairs as columns, a mapping {pair id: ForkSummary} in row order."""

import numpy as np
import pytest

from lerobot_fork.core import get_preset, mine_pairs
from lerobot_fork.core.forks import ForkSummary, ForkTable
from lerobot_fork.core.synthetic import planted_task


def _summaries():
    return [ForkSummary(pid, 40 + pid, 50 + pid, 3 + pid, 5 + pid, 12 + pid, pid % 2 == 0, 1.5 * pid, 0.25 * pid)
            for pid in (7, 2, 9)]


def test_the_table_gives_back_each_summary_by_pair_id_in_row_order():
    summaries = _summaries()
    table = ForkTable.of(summaries)
    assert list(table) == [7, 2, 9] and len(table) == 3
    assert [table[s.pair_id] for s in summaries] == summaries
    assert dict(table) == {s.pair_id: s for s in summaries} and ForkTable.of({s.pair_id: s for s in summaries}) == table
    assert table.rows([9, 3, 7]).tolist() == [2, -1, 0]
    for missing in (3, "7", True):
        with pytest.raises(KeyError):
            table[missing]
    assert list(table.take(np.array([2, 0]))) == [9, 7] and list(table.take(np.array([False, True, True]))) == [2, 9]
    assert list(ForkTable.concat([table.take([1]), table.take([2, 0])])) == [2, 9, 7]
    assert len(ForkTable.concat([])) == 0 and ForkTable.of([]).rows([1]).tolist() == [-1]


def test_the_table_of_mined_forks_holds_their_scalars():
    pairs = [p[:4] for p in planted_task(np.random.default_rng(5), pairs=4, dim=5, adim=2)]
    found = mine_pairs(pairs, get_preset("paper"), pair_ids=[10, 11, 12, 13])
    table = ForkTable.of(found)
    assert list(table.values()) == [ForkSummary.of(found[k]) for k in range(4)]
    assert all(type(v) is int for v in (table[10].tau_f, table[10].keep_len)) and type(table[10].fallback) is bool
