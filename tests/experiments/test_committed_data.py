import json
import tarfile
from pathlib import Path

ARCHIVE = Path(__file__).resolve().parents[2] / "recipes" / "lowdim_can" / "data" / "operator_mixed_s23.tar.xz"
SOURCE_SHA = "d14ac3d94b884472bc637b8d614b3633767deb0e3e6d4cb5cdb52acb3efb26c1"


def test_the_sweeps_committed_dataset_is_the_one_its_records_name_and_lerobot_opens_it(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    with tarfile.open(ARCHIVE) as tar:
        tar.extractall(tmp_path, filter="data")
    root = tmp_path / "operator_mixed_s23"
    assert json.loads((root / "meta" / "lerobot_fork.json").read_text())["source"]["sha256"] == SOURCE_SHA
    ds = LeRobotDataset("local/op23", root=root)
    assert ds.meta.total_episodes == 200 and ds.num_frames == ds.meta.total_frames
