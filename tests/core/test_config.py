import pytest

from lerobot_fork.core.config import PRESETS, MinerConfig, get_preset
from lerobot_fork.errors import ForkError

PAPER_VARIANTS = ["argmax_gate", "full_no_gates", "future6", "future24", "loose_gates", "smooth1", "state_future",
                  "action_only", "action_future", "state_gate_future", "action_state_gate", "future_only"]


def test_paper_defaults():
    c = MinerConfig()
    assert (c.chunk, c.future, c.smooth_width, c.min_prefix) == (8, 12, 5, 12)
    assert (c.score_quantile, c.state_quantile, c.future_quantile) == (0.8, 0.6, 0.7)
    assert (c.align, c.dtw_radius, c.selection) == ("time", 25, "earliest")
    assert get_preset("paper") == c


def test_every_table_variant_is_a_distinct_named_preset():
    for name in PAPER_VARIANTS:
        assert name in PRESETS and PRESETS[name].doc
    distinct = {PRESETS[n].config for n in PAPER_VARIANTS if n != "state_gate_future"}
    assert len(distinct) == len(PAPER_VARIANTS) - 1 and MinerConfig() not in distinct


def test_bad_values_are_rejected():
    with pytest.raises(ForkError):
        MinerConfig(align="banana")
    with pytest.raises(ForkError):
        MinerConfig(score_quantile=1.5)
    with pytest.raises(ForkError):
        MinerConfig(use_action=False, use_state=False, use_future=False)
    with pytest.raises(ForkError, match="unknown preset"):
        get_preset("nope")


def test_hash_is_stable_and_sensitive():
    assert MinerConfig().hash() == MinerConfig().hash()
    assert MinerConfig().hash() != MinerConfig(chunk=9).hash()
