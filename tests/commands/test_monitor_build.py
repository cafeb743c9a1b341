"""`lerobot-fork monitor-build`: a library from a curated dataset's truncation table, calibrated on its held-out
successes; the stall term's thresholds need twice the calibration attempts (alpha / 2 each), and too few end in
one error line with nothing written."""

import json

import pytest

from lerobot_fork.cli import main as cli_main
from lerobot_fork.data import CAN_PAIRED_SAMPLE


@pytest.fixture(scope="module")
def curated(tmp_path_factory):
    from lerobot_fork.curation.curate import CurateConfig, curate
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    tmp = tmp_path_factory.mktemp("monitor_build")
    root = tmp / "sample"
    convert_robomimic(CAN_PAIRED_SAMPLE, "local/can_sample", root)
    curate("local/can_sample", root, "local/curated", tmp / "curated",
           CurateConfig(rule="cop_prefix", train_pairs=(0, 1, 2), seed=0), report=False, progress=False)
    return root, tmp / "curated" / "meta" / "lerobot_fork_truncation.parquet"


def _args(root, table, out, *extra):
    return ["monitor-build", "--repo-id", "local/can_sample", "--root", str(root), "--table", str(table),
            "--out", str(out), *extra]


def test_monitor_build_writes_a_library_with_both_thresholds(curated, tmp_path, capsys):
    from lerobot_fork.monitor.library_io import load_library

    root, table = curated
    assert cli_main(_args(root, table, tmp_path / "lib", "--alpha", "0.4")) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["references"] == 6 and printed["successes"] == 3  # 3 train pairs: successes and prefixes
    assert printed["calibration_attempts"] == 9 and printed["alpha_per_term"] == 0.2
    assert not [k for k in printed if k.endswith("maxima")]  # the per-attempt lists stay in the library
    lib = load_library(tmp_path / "lib")
    assert lib.has_stall and lib.stall_threshold == printed["stall_threshold"] and lib.threshold == printed["threshold"]
    assert cli_main(_args(root, table, tmp_path / "plain", "--alpha", "0.2", "--phase-bins", "0")) == 0
    plain = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert "stall_threshold" not in plain and not load_library(tmp_path / "plain").has_stall


def test_too_few_calibration_successes_for_the_stall_term_is_one_error_and_no_output(curated, tmp_path, capsys):
    root, table = curated
    assert cli_main(_args(root, table, tmp_path / "lib")) == 2  # alpha 0.05: 39 needed, 9 held out
    err = capsys.readouterr().err
    assert err.startswith("lerobot-fork monitor-build: error:") and "at least 39" in err
    assert not (tmp_path / "lib").exists() and not list(tmp_path.iterdir())
