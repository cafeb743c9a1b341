import numpy as np
import pytest

from lerobot_fork.cli import main as cli_main
from lerobot_fork.evaluation.fork_accuracy import evaluate_forks, summarize_errors, write_fork_accuracy


def test_summarize_errors_by_hand():
    s = summarize_errors(np.array([0, -3, 5, 9, -25]))
    assert s["median_abs"] == 5 and s["mean_abs"] == pytest.approx(8.4)
    assert s["within_4"] == pytest.approx(0.4) and s["within_8"] == pytest.approx(0.6)
    assert s["max_abs"] == 25 and s["beyond_20"] == 1 and s["mean_signed"] == pytest.approx(-2.8)


def test_evaluate_forks_on_planted_pairs(planted_dataset, tmp_path, capsys):
    _, root, repo = planted_dataset(6)
    res = evaluate_forks(repo, root, presets=("paper", "smooth1"), aligns=("time", "dtw"), progress=False)
    assert len(res.per_pair) == 6 * 4
    allrow = res.summary[(res.summary.failure_mode == "all") & (res.summary.preset == "paper")
                         & (res.summary["align"] == "time")].iloc[0]
    errs = res.per_pair[(res.per_pair.preset == "paper") & (res.per_pair["align"] == "time")]["error"].abs()
    assert allrow.median_abs == errs.median() and allrow.pairs == 6
    assert allrow.median_abs <= 4  # planted divergences are found
    out = write_fork_accuracy(res, tmp_path / "acc")
    assert (out / "fork_accuracy.png").stat().st_size > 0 and "planted" in (out / "summary.md").read_text()
    assert cli_main(["evaluate-forks", "--repo-id", repo, "--root", str(root), "--out", str(tmp_path / "c")]) == 0
    assert "median_abs" in capsys.readouterr().out


def test_no_ground_truth_is_an_error(tmp_path):
    import h5py

    from lerobot_fork.datasets.robomimic_convert import convert_robomimic
    from lerobot_fork.errors import ForkError
    from lerobot_fork.testing import write_planted_hdf5

    hdf5 = write_planted_hdf5(tmp_path / "x.hdf5", 2)
    with h5py.File(hdf5, "r+") as f:
        for demo in f["data"].values():
            del demo.attrs["lerobot_fork_true_fork"]
    convert_robomimic(hdf5, "local/x", tmp_path / "ds")
    with pytest.raises(ForkError, match="true fork"):
        evaluate_forks("local/x", tmp_path / "ds", progress=False)


def test_truth_choice_and_a_missing_command_fork(tmp_path):
    import h5py

    from lerobot_fork.datasets.robomimic_convert import convert_robomimic
    from lerobot_fork.errors import ForkError
    from lerobot_fork.testing import write_planted_hdf5

    hdf5 = write_planted_hdf5(tmp_path / "x.hdf5", 3)
    with h5py.File(hdf5, "r+") as f:  # a command fork 5 steps after the switch, as a wrong_bin lift gives
        for demo in f["data"].values():
            if demo.attrs["lerobot_fork_role"] == "failure":
                demo.attrs["lerobot_fork_command_fork"] = demo.attrs["lerobot_fork_true_fork"] + 5
    convert_robomimic(hdf5, "local/x", tmp_path / "ds")
    by = {t: evaluate_forks("local/x", tmp_path / "ds", aligns=("time",), truth=t, progress=False).per_pair
          for t in ("command_fork", "true_fork")}
    assert (by["command_fork"]["error"] == by["true_fork"]["error"] - 5).all()
    assert set(by["command_fork"]["truth"]) == {"command_fork"}
    with pytest.raises(ForkError, match="truth must be"):
        evaluate_forks("local/x", tmp_path / "ds", truth="switch", progress=False)
    with h5py.File(hdf5, "r+") as f:
        for demo in f["data"].values():
            del demo.attrs["lerobot_fork_command_fork"]
    convert_robomimic(hdf5, "local/y", tmp_path / "old")
    with pytest.raises(ForkError, match="--truth true_fork") as err:
        evaluate_forks("local/y", tmp_path / "old", progress=False)
    assert err.value.key == "command_fork" and err.value.episode is not None
    assert len(evaluate_forks("local/y", tmp_path / "old", presets=("paper",), truth="true_fork",
                              progress=False).per_pair) == 3 * 2  # both alignments
    assert len(evaluate_forks("local/y", tmp_path / "old", truth="true_fork", progress=False).per_pair) == 3  # auto: DTW


@pytest.fixture(scope="module")
def can_sample(tmp_path_factory):
    from lerobot_fork.data import CAN_PAIRED_SAMPLE
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    root = tmp_path_factory.mktemp("can") / "sample"
    convert_robomimic(CAN_PAIRED_SAMPLE, "local/can_sample", root)
    return root


def test_action_onset_can_beats_paper_on_the_bundled_simulated_pairs(can_sample, tmp_path):
    # 12 robosuite pairs, all four failure modes; not used to choose the rule's numbers (docs/fork_accuracy.md)
    from lerobot_fork.core import get_preset
    from lerobot_fork.curation.curate import CurateConfig, curate

    res = evaluate_forks("local/can_sample", can_sample, presets=("paper", "action_onset_can"),
                         aligns=("time", "dtw"), progress=False)
    s = res.summary[res.summary.failure_mode == "all"].set_index(["preset", "align"])
    assert s.loc[("action_onset_can", "dtw"), "median_abs"] <= 2
    assert s.loc[("action_onset_can", "dtw"), "within_8"] > s.loc[("paper", "time"), "within_8"] + 0.25
    # curate with the preset cuts each failure at the same mined fork (the min_prefix floor aside)
    out = curate("local/can_sample", can_sample, "local/cut", tmp_path / "cut",
                 CurateConfig(preset="action_onset_can"), report=False, progress=False)
    fails = out.table[out.table.role == "failure"].set_index("pair_id")
    mined = res.per_pair[(res.per_pair.preset == "action_onset_can") & (res.per_pair["align"] == "dtw")]
    for pid, tau_f in zip(mined.pair_id, mined.tau_f):
        assert fails.loc[pid, "tau_f"] == tau_f
        assert fails.loc[pid, "keep_len"] == min(fails.loc[pid, "length"], max(12, tau_f))
    assert (fails.config_hash == get_preset("action_onset_can").hash()).all()
    # the curation summary scores its forks against the same truth as evaluate-forks (the command fork)
    fe = out.summary["fork_error"]
    errs = (mined.tau_f - mined.command_fork).abs()
    assert fe["truth"] == "command_fork" and fe["median_abs"] == pytest.approx(errs.median())
