import hashlib
import json

import pytest

from lerobot_fork.cli import main
from lerobot_fork.datasets.synthetic_robomimic import build_demos, write_robomimic


@pytest.fixture
def source(tmp_path):
    return write_robomimic(tmp_path / "can.hdf5", build_demos(2))


def test_convert_robomimic_writes_a_dataset(source, tmp_path, capsys):
    root = tmp_path / "out"
    code = main(
        [
            "convert",
            "robomimic",
            "--hdf5",
            str(source),
            "--repo-id",
            "local/can",
            "--root",
            str(root),
            "--cameras",
        ]
    )
    assert code == 0
    assert f"wrote {root}" in capsys.readouterr().out
    info = json.loads((root / "meta" / "info.json").read_text())
    assert (info["total_episodes"], info["fps"]) == (4, 20)
    assert (root / "meta" / "lerobot_fork.json").is_file()


def test_bad_input_exits_2_with_file_episode_and_key(tmp_path, capsys):
    demos = build_demos(2, lengths=[30, 30, 30, 12])
    source = write_robomimic(tmp_path / "short.hdf5", demos)
    before = hashlib.sha256(source.read_bytes()).hexdigest()
    root = tmp_path / "out"
    code = main(
        ["convert", "robomimic", "--hdf5", str(source), "--repo-id", "local/can", "--root", str(root)]
    )
    assert code == 2
    message = capsys.readouterr().err
    assert str(source) in message and "demo_3" in message and "fewer than the minimum 20" in message
    assert not root.exists()
    assert hashlib.sha256(source.read_bytes()).hexdigest() == before


def test_min_length_and_overwrite_flags(tmp_path):
    source = write_robomimic(tmp_path / "short.hdf5", build_demos(1, lengths=[30, 12]))
    args = [
        "convert",
        "robomimic",
        "--hdf5",
        str(source),
        "--repo-id",
        "local/can",
        "--root",
        str(tmp_path / "out"),
    ]
    assert main([*args, "--min-length", "10"]) == 0
    assert main([*args, "--min-length", "10"]) == 2  # exists
    assert main([*args, "--min-length", "10", "--overwrite", "--state-keys", "robot0_joint_pos"]) == 0
    info = json.loads((tmp_path / "out" / "meta" / "info.json").read_text())
    assert info["features"]["observation.state"]["shape"] == [7]


def test_unknown_adapter_exits_2(source, tmp_path, capsys):
    code = main(
        [
            "convert",
            "robomimic",
            "--hdf5",
            str(source),
            "--repo-id",
            "x/y",
            "--root",
            str(tmp_path / "o"),
            "--adapter",
            "nope",
        ]
    )
    assert code == 2
    assert "unknown adapter family 'nope'" in capsys.readouterr().err
