import numpy as np
import pandas as pd
import pytest
from scipy import stats

from lerobot_fork.experiments.stats import paired_comparison, results_table


def _runs():
    # fixed numbers: 4 split seeds, two methods, one train-pair count
    a = [0.80, 0.86, 0.90, 0.74]
    b = [0.40, 0.52, 0.30, 0.74]
    rows = [{"method": "cop", "split_seed": s, "train_pairs": 80, "success": v} for s, v in enumerate(a)]
    rows += [{"method": "all", "split_seed": s, "train_pairs": 80, "success": v} for s, v in enumerate(b)]
    return pd.DataFrame(rows), np.array(a), np.array(b)


def test_results_table_against_scipy():
    runs, a, _ = _runs()
    row = results_table(runs).set_index("method").loc["cop"]
    assert row.runs == 4 and row["mean"] == pytest.approx(a.mean()) and row["std"] == pytest.approx(a.std(ddof=1))
    lo, hi = stats.t.interval(0.95, 3, loc=a.mean(), scale=stats.sem(a))
    assert (row.ci95_low, row.ci95_high) == (pytest.approx(lo), pytest.approx(hi))
    assert (row["min"], row["max"]) == (0.74, 0.90)


def test_paired_comparison_against_scipy():
    runs, a, b = _runs()
    row = paired_comparison(runs, "cop", "all").iloc[0]
    assert row.p_value == pytest.approx(stats.ttest_rel(a, b).pvalue)
    assert row.delta == pytest.approx((a - b).mean())
    assert (row.wins, row.losses, row.ties) == (3, 0, 1)
    # matching is by split seed: dropping one seed of the baseline drops it from the pair
    short = runs[~((runs.method == "all") & (runs.split_seed == 0))]
    assert paired_comparison(short, "cop", "all").iloc[0].runs == 3
