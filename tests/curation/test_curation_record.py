"""What a curation records about itself (issue 18 item 2): the code revision, the full curate config, and a
curation hash that changes with every setting that changes what is curated."""

import json

import numpy as np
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


def _forks(res):
    fail = res.table[res.table.role == "failure"].set_index("pair_id")
    return fail[["tau_f", "keep_len"]].to_dict()


def test_roles_inferred_or_given_explicitly_give_identical_forks(plain, tmp_path):
    # the plain dataset: the gripper column is found discrete from its values, no quaternion from the names
    inferred = curate(REPO, plain, "local/o", tmp_path / "i", CurateConfig(), report=False, progress=False)
    assert inferred.summary["roles"]["discrete_action_columns"] == [2]
    explicit = curate(REPO, plain, "local/o", tmp_path / "e", CurateConfig(discrete_action_columns=("action:2",),
                                                                          quaternion_columns=()),
                      report=False, progress=False)
    assert _forks(inferred) == _forks(explicit)


def test_roles_from_the_roles_file_or_given_explicitly_give_identical_forks(tmp_path):
    from lerobot_fork.data import CAN_PAIRED_SAMPLE
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    root = tmp_path / "can"
    convert_robomimic(CAN_PAIRED_SAMPLE, "local/can", root)
    stored = json.loads((root / "meta" / "lerobot_fork_roles.json").read_text())
    a = curate("local/can", root, "local/o", tmp_path / "a", CurateConfig(), report=False, progress=False)
    b = curate("local/can", root, "local/o", tmp_path / "b",
               CurateConfig(quaternion_columns=tuple(stored["quaternion_columns"]),
                            discrete_action_columns=tuple(stored["discrete_action_columns"])),
               report=False, progress=False)
    assert a.summary["roles"]["source"]["quaternions"] == "roles file"
    assert b.summary["roles"]["source"]["quaternions"] == "override"
    assert _forks(a) == _forks(b)


@pytest.mark.parametrize("items", [[], [{"episode_index": 0, "keep_len": 5}],
                                   [{"a": k, "b": [k, None], "c": {"d": "é"}} for k in range(3)]])
def test_the_streamed_record_is_byte_for_byte_json_dump(tmp_path, items):
    from lerobot_fork.curation.curate import write_json

    head = {"format": "x", "miner": {"chunk": 8, "w": [0.5, 1.0]}, "warnings": []}
    write_json(tmp_path / "m" / "r.json", head, "episodes", iter(items))
    assert (tmp_path / "m" / "r.json").read_text() == json.dumps({**head, "episodes": items}, indent=1)
    assert [p.name for p in (tmp_path / "m").iterdir()] == ["r.json"]  # no partial file left
    with pytest.raises(ValueError, match="episodes"):
        write_json(tmp_path / "m" / "r.json", {**head, "episodes": []}, "episodes", [])


def test_the_curation_hash_of_pair_columns_is_the_hash_of_the_whole_text():
    """curation_hash encodes the pairs in pieces: the same sha256 as the text written at once (what earlier
    records' hashes are of), for more pairs than one piece."""
    import hashlib

    from lerobot_fork.curation.curate import _config_record, curation_hash
    from lerobot_fork.curation.pairs import PairColumns

    rng = np.random.default_rng(1)
    n = 25_003
    pairs = PairColumns(rng.permutation(n), rng.integers(0, 10**6, n), rng.integers(0, 10**6, n))
    summary = {"miner": {"chunk": 8}, "roles": {"state": ["a"]}, "calibration": None, "pairing": "stored pair ids",
               "labels": {"source": "labels file x"}, "rule": "ignored"}
    config = CurateConfig(seed=3)
    whole = json.dumps({"config": _config_record(config), "miner": {"chunk": 8}, "roles": {"state": ["a"]},
                        "calibration": None, "pairing": "stored pair ids", "labels": "labels file x",
                        "pairs": [[str(p), int(s), int(f)] for p, s, _, f in zip(pairs.pair_id, pairs.success,
                                                                                 pairs.distance, pairs.failure)]},
                       sort_keys=True, default=str).encode()
    expected = hashlib.sha256(whole).hexdigest()[:12]
    assert curation_hash(summary, config, pairs) == expected
    assert curation_hash(summary, config, [(p, s, f) for p, s, f, _ in pairs]) == expected
    assert curation_hash(summary, config, pairs[:-1]) != expected
