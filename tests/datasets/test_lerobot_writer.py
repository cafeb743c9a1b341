import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from lerobot.utils.constants import ACTION, DONE, OBS_IMAGES, OBS_STATE, REWARD

from lerobot_fork.datasets.lerobot_writer import (
    staged_directory,
    write_lerobot_dataset,
    write_with_add_frame,
)
from lerobot_fork.errors import ForkError

CAMERA = f"{OBS_IMAGES}.agentview"


def make_features(with_image: bool) -> dict:
    features = {
        OBS_STATE: {"dtype": "float32", "shape": (5,), "names": [f"s{i}" for i in range(5)]},
        ACTION: {"dtype": "float32", "shape": (3,), "names": ["x", "y", "g"]},
        REWARD: {"dtype": "float32", "shape": (1,), "names": None},
        DONE: {"dtype": "bool", "shape": (1,), "names": None},
    }
    if with_image:
        features[CAMERA] = {"dtype": "image", "shape": (6, 7, 3), "names": ["height", "width", "channels"]}
    return features


def make_episodes(count: int, with_image: bool, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    episodes = []
    for e in range(count):
        length = 12 + 3 * e
        episode = {
            OBS_STATE: rng.normal(size=(length, 5)),  # float64 on purpose: the writer casts
            ACTION: rng.uniform(-1, 1, size=(length, 3)).astype(np.float32),
            REWARD: (np.arange(length) == length - 1).astype(np.float32),
            DONE: np.arange(length) == length - 1,
            "task": "pick the can" if e % 2 == 0 else "place the can",
        }
        if with_image:
            episode[CAMERA] = rng.integers(0, 256, size=(length, 6, 7, 3), dtype=np.uint8)
        episodes.append(episode)
    return episodes


def files_of(root: Path) -> list[Path]:
    return sorted(p.relative_to(root) for p in root.rglob("*") if p.is_file())


@pytest.mark.parametrize("with_image,buffer", [(False, 10), (True, 10), (False, 4)])
def test_output_equals_lerobots_add_frame_loop(tmp_path, with_image, buffer):
    features, episodes = (
        make_features(with_image),
        make_episodes(13, with_image),
    )  # 13: two episode row groups (four with lerobot's metadata_buffer_size 4)
    reference = write_with_add_frame(tmp_path / "reference", "local/x", 20, features, episodes,
                                     metadata_buffer_size=buffer)
    fast = write_lerobot_dataset(tmp_path / "fast", "local/x", 20, features, episodes, metadata_buffer_size=buffer)
    groups = pq.ParquetFile(fast / "meta/episodes/chunk-000/file-000.parquet").metadata.num_row_groups
    assert groups == -(-13 // buffer)

    assert files_of(fast) == files_of(reference)
    for name in files_of(reference):
        if name.suffix == ".parquet":
            expected, found = pq.ParquetFile(reference / name), pq.ParquetFile(fast / name)
            assert found.read().equals(expected.read()), name
            assert found.metadata.num_row_groups == expected.metadata.num_row_groups, name
        elif name.name == "stats.json":  # the same numbers; lerobot's key order follows the hash seed, ours is fixed
            assert json.loads((fast / name).read_text()) == json.loads((reference / name).read_text())
        else:  # info.json: lerobot's own serialisation
            assert (fast / name).read_text() == (reference / name).read_text(), name


def test_reloads_with_lerobot_and_keeps_the_arrays(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features, episodes = make_features(True), make_episodes(3, True)
    root = write_lerobot_dataset(tmp_path / "ds", "local/x", 20, features, episodes)
    dataset = LeRobotDataset("local/x", root=root)
    assert dataset.num_episodes == 3
    assert dataset.num_frames == sum(len(e[ACTION]) for e in episodes)
    start = int(dataset.meta.episodes[1]["dataset_from_index"])
    frame = dataset[start + 4]
    np.testing.assert_array_equal(frame[OBS_STATE].numpy(), episodes[1][OBS_STATE][4].astype(np.float32))
    np.testing.assert_array_equal(frame[ACTION].numpy(), episodes[1][ACTION][4])
    image = (frame[CAMERA].numpy() * 255).round().astype(np.uint8)  # lerobot gives [C, H, W] in [0, 1]
    np.testing.assert_array_equal(image.transpose(1, 2, 0), episodes[1][CAMERA][4])
    assert frame["task"] == "place the can"


def test_existing_output_is_refused_then_replaced_with_overwrite(tmp_path):
    features = make_features(False)
    root = write_lerobot_dataset(tmp_path / "ds", "local/x", 20, features, make_episodes(2, False))
    with pytest.raises(ForkError, match="output exists"):
        write_lerobot_dataset(root, "local/x", 20, features, make_episodes(1, False))
    write_lerobot_dataset(root, "local/x", 20, features, make_episodes(1, False), overwrite=True)
    assert json.loads((root / "meta/info.json").read_text())["total_episodes"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]  # no staging folders left


def test_overwrite_refuses_a_folder_that_is_not_a_dataset(tmp_path):
    (tmp_path / "home").mkdir()
    (tmp_path / "home" / "notes.txt").write_text("keep me")
    with pytest.raises(ForkError, match="refusing to overwrite"):
        write_lerobot_dataset(
            tmp_path / "home", "local/x", 20, make_features(False), make_episodes(1, False), overwrite=True
        )
    assert (tmp_path / "home" / "notes.txt").read_text() == "keep me"


@pytest.mark.parametrize("interruption", [KeyboardInterrupt, RuntimeError])
def test_interrupted_write_leaves_no_output(tmp_path, interruption):
    def episodes():
        yield from make_episodes(2, True)
        raise interruption("stopped")

    with pytest.raises(interruption):
        write_lerobot_dataset(tmp_path / "ds", "local/x", 20, make_features(True), episodes())
    assert list(tmp_path.iterdir()) == []


def test_interrupted_overwrite_keeps_the_old_dataset(tmp_path):
    features = make_features(False)
    root = write_lerobot_dataset(tmp_path / "ds", "local/x", 20, features, make_episodes(2, False))
    before = {name: (root / name).read_bytes() for name in files_of(root)}

    def episodes():
        yield make_episodes(1, False)[0]
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_lerobot_dataset(root, "local/x", 20, features, episodes(), overwrite=True)
    assert {name: (root / name).read_bytes() for name in files_of(root)} == before


def test_before_publish_writes_into_the_staged_dataset(tmp_path):
    seen = []

    def add_note(staging: Path):
        seen.append(staging)
        (staging / "meta" / "note.json").write_text("{}")

    root = write_lerobot_dataset(
        tmp_path / "ds", "local/x", 20, make_features(False), make_episodes(1, False), before_publish=add_note
    )
    assert seen and seen[0] != root
    assert (root / "meta" / "note.json").is_file()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda e: e.pop(ACTION), "missing"),
        (lambda e: e.update(extra=np.zeros(len(e[ACTION]))), "extra"),
        (lambda e: e.update({ACTION: e[ACTION][:-1]}), "frames where the other features have"),
        (lambda e: e.update({OBS_STATE: e[OBS_STATE][:, :4]}), "expected shape"),
        (lambda e: e.update({CAMERA: e[CAMERA].astype(np.float32)}), "image must be uint8"),
        (lambda e: e.update(task=""), "task"),
    ],
)
def test_bad_episode_is_refused_and_leaves_no_output(tmp_path, change, message):
    episodes = make_episodes(2, True)
    change(episodes[1])
    with pytest.raises(ForkError, match=message) as err:
        write_lerobot_dataset(tmp_path / "ds", "local/x", 20, make_features(True), episodes)
    assert err.value.episode == 1
    assert list(tmp_path.iterdir()) == []


def test_no_episodes_is_an_error(tmp_path):
    with pytest.raises(ForkError, match="no episodes"):
        write_lerobot_dataset(tmp_path / "ds", "local/x", 20, make_features(False), [])
    assert list(tmp_path.iterdir()) == []


def test_staged_directory_moves_into_place_only_on_success(tmp_path):
    with staged_directory(tmp_path / "out") as staging:
        staging.mkdir()
        (staging / "a.txt").write_text("a")
        assert not (tmp_path / "out").exists()
    assert (tmp_path / "out" / "a.txt").read_text() == "a"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_staging_folders_of_killed_runs_are_removed_by_the_next_run(tmp_path, capsys):
    import os
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    killed = subprocess.run([sys.executable, "-c", (
        "import os, pathlib, signal\n"
        "from lerobot_fork.datasets.lerobot_writer import staged_directory\n"
        f"with staged_directory(pathlib.Path({str(out)!r})) as staging:\n"
        "    staging.mkdir(); (staging / 'half_written.parquet').write_bytes(b'PAR1')\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n")], check=False)
    assert killed.returncode == -9
    stale = [p for p in tmp_path.iterdir() if p.name.startswith(".out.partial-")]
    assert len(stale) == 1 and (stale[0] / "out" / "half_written.parquet").is_file()  # what kill -9 leaves

    keep = {  # look-alikes that are not a killed run of ours: left alone
        "not tempfile's pattern": tmp_path / ".out.partial-mine",
        "another output's": tmp_path / ".other.partial-abcd1234",
        "a live run's": tmp_path / ".out.partial-live_run",
        "newer than this run": tmp_path / ".out.partial-future00",
    }
    for folder in keep.values():
        folder.mkdir()
    (keep["a live run's"] / ".lerobot_fork_owner").write_text(f"{os.getppid()} {__import__('socket').gethostname()}")
    (tmp_path / ".out.partial-file0000").write_text("a file, not a staging folder")
    past = time.time() - 60
    for folder in [*stale, *keep.values()]:
        os.utime(folder, (past, past))
    os.utime(keep["newer than this run"], (time.time() + 3600,) * 2)

    write_lerobot_dataset(out, "local/x", 20, make_features(False), make_episodes(2, False))
    assert not stale[0].exists() and (out / "meta" / "info.json").is_file()
    assert all(folder.is_dir() for folder in keep.values()) and (tmp_path / ".out.partial-file0000").is_file()
    err = capsys.readouterr().err
    assert f"removed staging folder {stale[0]} of an earlier run that was killed" in err
    live = keep["a live run's"]
    assert f"left staging folder {live} in place" in err
    assert err.count("staging folder") == 2
