import json

import numpy as np
import pandas as pd
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.curation.labels import episode_labels, read_labels_file
from lerobot_fork.errors import ForkError
from lerobot_fork.testing import write_plain_lerobot_dataset


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """Datasets written with lerobot's own API: {labels kind: (root, truth)}."""
    base = tmp_path_factory.mktemp("plain")
    out = {}
    for kind in ("next.success", "next.reward", None):
        root = base / str(kind)
        out[kind] = (root, write_plain_lerobot_dataset(root, pairs=3, seed=1, labels=kind))
    return out


def _ds(root):
    return LeRobotDataset("local/plain", root=root, video_backend="pyav")


@pytest.mark.parametrize("kind", ["next.success", "next.reward"])
def test_frame_level_labels(plain, kind):
    root, truth = plain[kind]
    labels = episode_labels(_ds(root))
    assert _as_dict(labels.success) == truth["success"]
    assert labels.source.startswith(kind) and labels.pair_ids is None


def test_reward_threshold(plain):
    root, truth = plain["next.reward"]
    assert _as_dict(episode_labels(_ds(root), success_from="reward>=1.5").success) == \
        {e: False for e in truth["success"]}
    assert _as_dict(episode_labels(_ds(root), success_from="reward>=1").success) == truth["success"]


@pytest.mark.parametrize("suffix", [".csv", ".json", ".parquet"])
def test_labels_file_with_pair_ids(plain, tmp_path, suffix):
    root, truth = plain[None]
    frame = pd.DataFrame({"episode_index": list(truth["success"]), "success": list(truth["success"].values()),
                          "pair_id": [truth["pair_id"][e] for e in truth["success"]]})
    path = tmp_path / f"labels{suffix}"
    if suffix == ".csv":
        frame.to_csv(path, index=False)
    elif suffix == ".json":
        path.write_text(frame.to_json(orient="records"))
    else:
        frame.to_parquet(path)
    labels = episode_labels(_ds(root), labels_file=path)
    assert _as_dict(labels.success) == truth["success"] and _as_dict(labels.pair_ids) == truth["pair_id"]
    assert labels.source == f"labels file labels{suffix}"


def test_no_labels_lists_the_ways(plain):
    root, _ = plain[None]
    with pytest.raises(ForkError, match="no outcome labels.*--labels FILE.*next.success.*next.reward.*meta/episodes"):
        episode_labels(_ds(root))


def test_contradiction_is_an_error_unless_explicit(plain, tmp_path):
    root, truth = plain["next.success"]
    flipped = {e: (not v if e == 2 else v) for e, v in truth["success"].items()}
    path = tmp_path / "labels.csv"
    pd.DataFrame({"episode_index": list(flipped), "success": list(flipped.values())}).to_csv(path, index=False)
    labels = episode_labels(_ds(root), labels_file=path)  # explicit: the file wins, the disagreement is reported
    assert _as_dict(labels.success) == flipped and labels.overridden == {"next.success": [2]}
    sidecar = {"episodes": [{"episode_index": e, "success": flipped[e], "pair_id": None} for e in flipped]}
    with pytest.raises(ForkError, match=r"next.success and sidecar differ on episodes \[2\]"):
        episode_labels(_ds(root), sidecar=sidecar)
    assert _as_dict(episode_labels(_ds(root), sidecar=sidecar, success_from="sidecar").success) == flipped


def test_episode_level_column(plain, tmp_path):
    import shutil

    root, truth = plain[None]
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    path = next((copy / "meta" / "episodes").rglob("*.parquet"))
    frame = pd.read_parquet(path)
    frame["success"] = [truth["success"][e] for e in frame["episode_index"]]
    frame.to_parquet(path)
    labels = episode_labels(_ds(copy))
    assert labels.source == "episodes:success" and _as_dict(labels.success) == truth["success"]


@pytest.mark.parametrize("rows, match", [
    ([{"episode_index": 0, "success": True}], "missing"),
    ([{"episode_index": e, "success": "maybe"} for e in range(6)], "success must be true/false"),
    ([{"episode_index": 0, "success": True}] * 2 + [{"episode_index": e, "success": True} for e in range(1, 6)],
     "more than once"),
    ([{"episode_index": e, "success": True, "pair_id": 0 if e else None} for e in range(6)], "some episodes only"),
])
def test_bad_labels_file(tmp_path, rows, match):
    path = tmp_path / "labels.json"
    path.write_text(json.dumps(rows))
    with pytest.raises(ForkError, match=match) as err:
        read_labels_file(path, 6)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("kind", ["next.success", "next.reward"])
def test_labels_from_the_scan_equal_labels_read_from_the_frames(plain, kind):
    """curate takes the frame-level flags from its scan; they must label as a direct read does."""
    from lerobot_fork.curation import stream
    from lerobot_fork.curation.curate import CurateConfig
    from lerobot_fork.curation.engines import LocalEngine
    from lerobot_fork.curation.labels import flag_features
    from lerobot_fork.curation.roles import column_roles
    from lerobot_fork.datasets.source import open_source_metadata

    root, _ = plain[kind]
    source = open_source_metadata("local/plain", root, progress=False)
    inputs = stream.EpisodeInputs(source, column_roles(source), CurateConfig())
    flags = flag_features(source)
    assert kind in flags
    scan = stream.scan(LocalEngine(), lambda: inputs, inputs, range(source.meta.total_episodes), flags=flags,
                       part=2, progress=False)
    for success_from in (None, kind, *(["reward>=1.5", "reward>=1"] if kind == "next.reward" else [])):
        direct = episode_labels(source, success_from=success_from)
        scanned = episode_labels(source, success_from=success_from, flags=scan.flags)
        assert scanned.as_report() == direct.as_report() and scanned.pair_ids is direct.pair_ids is None
        np.testing.assert_array_equal(scanned.success, direct.success)


def _as_dict(column) -> dict:
    """{episode: value} of a labels column."""
    return dict(enumerate(column.tolist()))
