"""What a curation records about itself (issue 18 item 2): the code revision, the full curate config, and a
curation hash that changes with every setting that changes what is curated."""

import json

import pytest

from lerobot_fork.curation.curate import CurateConfig, curate
from lerobot_fork.provenance import code_revision
from lerobot_fork.testing import write_plain_lerobot_dataset

REPO = "local/plain"


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec") / "plain"
    write_plain_lerobot_dataset(root, REPO, pairs=4, seed=2)
    return root


def _hash(root, tmp_path, name, **kw):
    res = curate(REPO, root, "local/o", tmp_path / name, CurateConfig(**kw), report=False, progress=False)
    return res.summary["curation_hash"], res


def test_records_name_the_code_and_every_setting(plain, tmp_path):
    h, res = _hash(plain, tmp_path, "a")
    record = json.loads((tmp_path / "a" / "meta" / "lerobot_fork_curation.json").read_text())
    assert record["code_revision"] == code_revision() == res.summary["code_revision"]
    assert record["curation_hash"] == h and record["curate_config"]["preset"] == "auto"
    assert record["calibration"]["null_pairs"] == 4  # what auto learned on this dataset
    assert _hash(plain, tmp_path, "b")[0] == h  # same input and config: same hash
    changed = [_hash(plain, tmp_path, f"c{k}", **kw)[0] for k, kw in enumerate(
        [{"quaternion_continuity": False}, {"preset": "paper"}, {"rule": "bc_all"}, {"seed": 1},
         {"discrete_action_columns": ()}, {"min_prefix": 5}])]
    assert h not in changed and len(set(changed)) == len(changed)
