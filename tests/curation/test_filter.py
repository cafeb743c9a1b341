"""FilteredDataset yields exactly the kept frames, padded at the new end as lerobot pads at a real end.

The reference for "exactly as lerobot" is a physically truncated LeRobotDataset written with lerobot's own
add_frame / save_episode loop from the same kept prefixes (copies included): its items, under the same
delta_timestamps, must equal the filtered items key by key, and its stats.json the filtered meta.stats.
"""

from __future__ import annotations

import contextlib
import doctest
import json

import numpy as np
import pandas as pd
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_fork.curation import filter as filter_module
from lerobot_fork.curation.filter import (
    FilteredDataset,
    FilteredEpisodeSampler,
    load_truncation_table,
    validate_truncation_table,
)
from lerobot_fork.errors import ForkError

FPS = 20
DIMS = {OBS_STATE: 9, OBS_ENV_STATE: 14, ACTION: 7}
FEATURES = {key: {"dtype": "float32", "shape": (dim,), "names": None} for key, dim in DIMS.items()}
LENGTHS = (40, 36, 42, 38)
# episode: (keep_len, multiplicity). 0 = whole success; 1 = failure cut to 12 frames, twice; 2 dropped;
# 3 cut to 2 frames (shorter than every chunk).
PLAN = {0: (40, 1), 1: (12, 2), 2: (0, 0), 3: (2, 1)}
COMPARED = (ACTION, OBS_STATE, OBS_ENV_STATE, "timestamp", "frame_index", "task_index", "task")

DELTAS = {  # name: {key: frame offsets}
    "act": {ACTION: list(range(10))},
    "diffusion": {OBS_STATE: [-1, 0], OBS_ENV_STATE: [-1, 0], ACTION: list(range(-1, 15))},
    # gaps and future observations: the last kept frame is not always among an item's own queries
    "sparse": {OBS_STATE: [-1, 3], OBS_ENV_STATE: [-1, 0, 1, 3], ACTION: [0, 2, 5]},
}


def _frames(seed: int = 0):
    """[(episode frames {key: [T, D]})] with frame identity in the first column of the state."""
    rng = np.random.default_rng(seed)
    out, start = [], 0
    for length in LENGTHS:
        frames = {key: rng.normal(size=(length, dim)).astype(np.float32) for key, dim in DIMS.items()}
        frames[OBS_STATE][:, 0] = np.arange(start, start + length)
        out.append(frames)
        start += length
    return out


def _write(root, episodes, repo_id="local/x"):
    ds = LeRobotDataset.create(repo_id=repo_id, fps=FPS, features=FEATURES, root=root, use_videos=False)
    for frames in episodes:
        for t in range(len(frames[ACTION])):
            ds.add_frame({**{key: frames[key][t] for key in DIMS}, "task": "PickPlaceCan"})
        ds.save_episode()
    ds.finalize()
    return root


def _table(plan=PLAN):
    rows = []
    for ep, (keep, mult) in plan.items():
        fail = ep % 2 == 1
        rows.append({"episode_index": ep, "pair_id": ep // 2, "role": "failure" if fail else "success",
                     "split": "train", "length": LENGTHS[ep] if ep < len(LENGTHS) else keep,
                     "tau_s": 7 if fail else None, "tau_f": keep if fail else None, "keep_len": keep,
                     "multiplicity": mult, "score_max": 2.5 if fail else None, "score_median": 0.5 if fail else None,
                     "fallback": False if fail else None, "rule": "cop_prefix", "config_hash": "c0ffee"})
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    """(source dataset root, physically truncated reference root)."""
    base = tmp_path_factory.mktemp("filter")
    episodes = _frames()
    source = _write(base / "source", episodes)
    kept = [{k: v[:keep] for k, v in episodes[ep].items()} for ep, (keep, mult) in PLAN.items()
            for _ in range(mult) if keep > 0]
    reference = _write(base / "reference", kept, repo_id="local/ref")
    return source, reference


def _open(root, deltas=None, episodes=None, repo_id="local/x"):
    delta_timestamps = None if deltas is None else {k: [d / FPS for d in v] for k, v in deltas.items()}
    return LeRobotDataset(repo_id, root=root, delta_timestamps=delta_timestamps, episodes=episodes)


def _expected_sources():
    starts = np.concatenate([[0], np.cumsum(LENGTHS)])
    return [int(starts[ep] + t) for ep, (keep, mult) in PLAN.items() for _ in range(mult) for t in range(keep)]


def test_yields_exactly_the_kept_frames_with_copies(roots):
    source, _ = roots
    filtered = FilteredDataset(_open(source), _table())
    expected = _expected_sources()
    assert len(filtered) == filtered.num_frames == len(expected) == 40 + 2 * 12 + 2
    assert filtered.num_episodes == 4 and filtered.episodes == [0, 1, 3]
    assert filtered.source_indices().tolist() == expected
    seen = [int(filtered[k]["index"]) for k in range(len(filtered))]
    assert seen == expected
    assert [float(filtered[k][OBS_STATE][0]) for k in range(len(filtered))] == expected
    assert filtered.episode_ranges == {0: (0, 40), 1: (40, 52), 3: (118, 120)}
    assert filtered.item_ranges == [(0, 40), (40, 52), (52, 64), (64, 66)]
    assert int(filtered[-1]["index"]) == expected[-1]
    with pytest.raises(IndexError):
        filtered[len(filtered)]


@pytest.mark.parametrize("name", list(DELTAS))
def test_items_equal_a_physically_truncated_dataset(roots, name):
    source, reference = roots
    deltas = DELTAS[name]
    filtered = FilteredDataset(_open(source, deltas), _table())
    truncated = _open(reference, deltas, repo_id="local/ref")
    assert len(filtered) == len(truncated)
    pad_keys = [f"{key}_is_pad" for key in deltas]
    padded_at_new_end = 0
    for k in range(len(filtered)):
        got, want = filtered[k], truncated[k]
        assert set(got) == set(want)
        for key in (*COMPARED, *pad_keys):
            if isinstance(want[key], torch.Tensor):
                assert torch.equal(got[key], want[key]), (name, k, key)
            else:
                assert got[key] == want[key], (name, k, key)
        # the frame itself is the source frame, not the reference's renumbered one
        assert int(got["index"]) == filtered.source_index(k)
        padded_at_new_end += int(k in range(40, 66) and bool(got[f"{ACTION}_is_pad"].any()))
    assert padded_at_new_end > 0  # the truncated episodes do pad at their new end


def test_padding_clamps_to_the_last_kept_frame(roots):
    source, _ = roots
    filtered = FilteredDataset(_open(source, DELTAS["act"]), _table())
    full = _open(source, DELTAS["act"])
    item = filtered[40 + 8]  # episode 1, frame 8 of 12 kept: chunk frames 8..17, 12.. past the new end
    pad = item[f"{ACTION}_is_pad"]
    assert pad.tolist() == [False] * 4 + [True] * 6
    last_kept = full[40 + 11][ACTION][0]  # the source's action at episode 1, frame 11
    assert all(torch.equal(item[ACTION][j], last_kept) for j in range(3, 10))
    assert torch.equal(item[ACTION][:4], full[40 + 8][ACTION][:4])
    # lerobot itself would have served frames 12..17 of the failure here, unpadded
    assert not full[40 + 8][f"{ACTION}_is_pad"].any()


def test_stats_recomputed_over_kept_frames_match_the_truncated_dataset(roots):
    source, reference = roots
    wrapped = _open(source)
    before = {k: {s: np.array(v) for s, v in st.items()} for k, st in wrapped.meta.stats.items()}
    filtered = FilteredDataset(wrapped, _table())
    truncated = _open(reference, repo_id="local/ref")
    for key in DIMS:
        for stat, value in truncated.meta.stats[key].items():
            np.testing.assert_allclose(filtered.meta.stats[key][stat], value, rtol=1e-5, atol=1e-6,
                                       err_msg=f"{key} {stat}")
    assert int(filtered.meta.stats[ACTION]["count"][0]) == len(filtered)
    # the wrapped dataset's own metadata is untouched
    assert wrapped.meta.stats is not filtered.meta.stats
    for key, st in before.items():
        for stat, value in st.items():
            np.testing.assert_array_equal(wrapped.meta.stats[key][stat], value)
    assert not np.allclose(filtered.meta.stats[ACTION]["mean"], wrapped.meta.stats[ACTION]["mean"])
    # stats="source" keeps the wrapped metadata object itself
    assert FilteredDataset(wrapped, _table(), stats="source").meta is wrapped.meta


def test_episode_filtered_source(roots):
    source, _ = roots
    wrapped = _open(source, DELTAS["act"], episodes=[1, 3])
    filtered = FilteredDataset(wrapped, _table())  # the table may list more episodes than are selected
    assert filtered.episodes == [1, 3]
    assert filtered.episode_ranges == {1: (0, 12), 3: (36, 38)}  # relative rows of the selected episodes
    expected = [s for s in _expected_sources() if s >= 40]
    assert [int(filtered[k]["index"]) for k in range(len(filtered))] == expected
    assert filtered[0][f"{ACTION}_is_pad"].tolist() == [False] * 10
    assert filtered[len(filtered) - 1][f"{ACTION}_is_pad"].tolist() == [False] + [True] * 9


def test_missing_episodes_error_keep_drop(roots):
    source, _ = roots
    wrapped = _open(source)
    partial = _table({0: (40, 1), 1: (12, 1)})
    with pytest.raises(ForkError, match=r"does not cover 2 episode\(s\) of the dataset: \[2, 3\]"):
        FilteredDataset(wrapped, partial)
    kept = FilteredDataset(wrapped, partial, missing="keep")
    assert kept.episodes == [0, 1, 2, 3] and len(kept) == 40 + 12 + 42 + 38
    dropped = FilteredDataset(wrapped, partial, missing="drop")
    assert dropped.episodes == [0, 1] and len(dropped) == 52
    with pytest.raises(ForkError, match="missing must be one of"):
        FilteredDataset(wrapped, partial, missing="ignore")


def test_table_mismatching_the_dataset_is_an_error(roots):
    source, _ = roots
    wrapped = _open(source)
    too_long = _table({**PLAN, 1: (37, 1)})
    with pytest.raises(ForkError, match="episode 1, key keep_len: keep_len 37 exceeds the episode's 36 frames"):
        FilteredDataset(wrapped, too_long)
    foreign = pd.concat([_table(), _table({7: (3, 1)})], ignore_index=True)
    with pytest.raises(ForkError, match=r"does not have: \[7\]"):
        FilteredDataset(wrapped, foreign)
    wrong_length = _table().assign(length=[40, 36, 42, 39])
    with pytest.raises(ForkError, match="episode 3, key length: the table says the episode has 39 frames"):
        FilteredDataset(wrapped, wrong_length)
    with pytest.raises(ForkError, match="keeps no frame"):
        FilteredDataset(wrapped, _table({e: (0, 0) for e in range(4)}))


def test_load_truncation_table_parquet_and_json_as_curate_writes_them(tmp_path):
    from lerobot_fork.core.forks import ForkSummary
    from lerobot_fork.core.rules import Curation
    from lerobot_fork.curation.records import EpisodeRecords
    from lerobot_fork.curation.truncation import truncation_table, write_table

    records = EpisodeRecords(range(4), [True, False, True, False], [0, 0, 1, 1], [True] * 4, np.zeros((4, 1)), (1,))
    pairs = [(0, 0, 1, None), (1, 2, 3, None)]
    forks = {0: ForkSummary(0, LENGTHS[0], LENGTHS[1], 7, 12, 12, False, 2.5, 0.5)}  # pair 1 skipped
    curation = Curation("cop_prefix", (0, 1), np.array([40, 12]), np.array([1, 2]))
    frame = truncation_table(records, np.array(LENGTHS), pairs, forks, curation, set(), {1: "too short"},
                             rule="cop_prefix", config_hash="c0ffee")
    parquet, js = write_table(frame, tmp_path)
    for path in (parquet, js):
        table = load_truncation_table(path)
        assert table["episode_index"].tolist() == [0, 1, 2, 3]
        assert table["keep_len"].dtype == np.int64 and table["multiplicity"].tolist() == [1, 2, 1, 0]
        assert table["tau_f"].isna().tolist() == [False, False, True, True]
        assert str(table["tau_f"].dtype) == "Int64" and str(table["fallback"].dtype) == "boolean"
        assert table["fallback"].isna().tolist() == [False, False, True, True]
        assert table["split"].tolist() == ["train", "train", "skipped", "skipped"]
    with pytest.raises(ForkError, match="must be a .parquet or .json"):
        load_truncation_table(tmp_path / "table.csv")
    with pytest.raises(ForkError, match="no such truncation table"):
        load_truncation_table(tmp_path / "absent.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ForkError, match="bad.json: cannot read"):
        load_truncation_table(tmp_path / "bad.json")


@pytest.mark.parametrize("column, value, message", [
    ("keep_len", None, "key keep_len: must not be null"),
    ("keep_len", 3.5, "key keep_len: must hold integers"),
    ("multiplicity", -1, "key multiplicity: must be >= 0"),
    ("episode_index", 0, "key episode_index: episodes listed more than once: \\[0\\]"),
    ("tau_f", "seven", "key tau_f: must hold integers or null"),
    ("role", "winner", "key role: must be one of"),
    ("fallback", "yes", "key fallback: must be true, false or null"),
    ("score_max", "high", "key score_max: must be a number or null"),
    ("rule", None, "key rule: must be a string"),
])
def test_table_validation_names_file_and_column(tmp_path, column, value, message):
    rows = _table().to_dict("records")
    rows[1][column] = value
    path = tmp_path / "table.json"
    path.write_text(json.dumps(rows))
    with pytest.raises(ForkError, match=f"file {path}, (episode 1, )?{message}"):
        load_truncation_table(path)


def test_missing_column_is_named(tmp_path):
    path = tmp_path / "t.parquet"
    _table().drop(columns="config_hash").to_parquet(path)
    with pytest.raises(ForkError, match=f"file {path}, key config_hash: the truncation table has no column"):
        load_truncation_table(path)


def test_sampler_respects_new_ends(roots):
    source, _ = roots
    filtered = FilteredDataset(_open(source, DELTAS["act"]), _table())
    plain = list(FilteredEpisodeSampler(filtered))
    assert plain == list(range(len(filtered)))
    dropped = list(FilteredEpisodeSampler(filtered, drop_n_last_frames=3))
    # copies end at 40, 52, 64, 66: their last 3 frames go; the 2-frame copy goes entirely
    assert dropped == list(range(37)) + list(range(40, 49)) + list(range(52, 61))
    first = list(FilteredEpisodeSampler(filtered, drop_n_last_frames=3, shuffle=True, seed=7))
    again = list(FilteredEpisodeSampler(filtered, drop_n_last_frames=3, shuffle=True, seed=7))
    other = list(FilteredEpisodeSampler(filtered, drop_n_last_frames=3, shuffle=True, seed=8))
    assert first == again and first != other and first != dropped
    assert sorted(first) == dropped
    sampler = FilteredEpisodeSampler(filtered, shuffle=True, seed=7)
    epoch0, epoch1 = list(sampler), list(sampler)
    assert epoch0 != epoch1 and sorted(epoch0) == sorted(epoch1) == plain
    with pytest.raises(ForkError, match="No valid frames remain"):
        FilteredEpisodeSampler(filtered, drop_n_last_frames=40)


def test_dataloader_batches_through_the_sampler(roots):
    source, _ = roots
    filtered = FilteredDataset(_open(source, DELTAS["act"]), _table())
    loader = torch.utils.data.DataLoader(filtered, batch_size=8, sampler=FilteredEpisodeSampler(filtered, seed=1,
                                                                                               shuffle=True))
    indices, pads = [], 0
    for batch in loader:
        assert batch[ACTION].shape[1:] == (10, 7) and batch[f"{ACTION}_is_pad"].shape[1:] == (10,)
        indices += batch["index"].tolist()
        pads += int(batch[f"{ACTION}_is_pad"].sum())
    assert sorted(indices) == sorted(_expected_sources())
    assert pads > 0


def test_docstring_examples():
    result = doctest.testmod(filter_module)
    assert result.attempted > 0 and result.failed == 0


def test_validate_accepts_a_dataframe_with_extra_columns():
    table = validate_truncation_table(_table().assign(note="x"))
    assert table["note"].tolist() == ["x"] * 4


def _write_robomimic_pairs(path, lengths, seed=3):
    """A tiny RoboMimic-layout file of success/failure pairs (demo 2k succeeds, 2k+1 fails from the same start)."""
    import h5py

    rng = np.random.default_rng(seed)
    obs_dims = {"robot0_eef_pos": 3, "robot0_eef_quat": 4, "robot0_gripper_qpos": 2, "object": 14,
                "robot0_joint_pos": 7}
    env_args = {"env_name": "PickPlaceCan", "type": 1, "env_kwargs": {"control_freq": 20, "robots": ["Panda"]}}
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps(env_args)
        data.attrs["total"] = int(sum(lengths))
        for k, length in enumerate(lengths):
            g = data.create_group(f"demo_{k}")
            states = np.random.default_rng(1000 + k // 2).normal(size=(length, 71))
            states[1:] += rng.normal(size=(length - 1, 71))
            rewards = np.zeros(length)
            rewards[-1] = float(k % 2 == 0)
            dones = np.zeros(length, dtype=np.int64)
            dones[-1] = 1
            for name, value in (("actions", rng.uniform(-1, 1, (length, 7))), ("states", states),
                                ("rewards", rewards), ("dones", dones)):
                g.create_dataset(name, data=value)
            for key, dim in obs_dims.items():
                g.create_dataset(f"obs/{key}", data=rng.normal(size=(length, dim)))
            g.attrs["num_samples"] = length
            g.attrs["model_file"] = f"<mujoco model='{k}'/>"
        names = [f"demo_{k}".encode() for k in range(len(lengths))]
        f.create_dataset("mask/train", data=np.array(names[:-2], dtype="S"))
        f.create_dataset("mask/valid", data=np.array(names[-2:], dtype="S"))


@pytest.mark.slow
def test_filter_route_equals_the_curated_route(tmp_path):
    """`lerobot-fork curate` writes a table and a physically truncated copy; the filter over the source with that
    table yields the copy's items (action chunks and observation history, padding included) and its stats."""
    from lerobot_fork.curation.curate import CurateConfig, curate
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    _write_robomimic_pairs(tmp_path / "demo.hdf5", [60, 45, 58, 50, 62, 40, 55, 48])
    source = convert_robomimic(tmp_path / "demo.hdf5", "local/e2e", tmp_path / "source")
    result = curate("local/e2e", source, "local/e2e_curated", tmp_path / "curated",
                    CurateConfig(on_bad_pair="skip"), report=False, progress=False)
    table = tmp_path / "curated" / "meta" / "lerobot_fork_truncation.parquet"
    assert (result.table["keep_len"] < result.table["length"]).any()  # some failure is cut
    deltas = {**DELTAS["diffusion"], ACTION: list(range(10))}
    filtered = FilteredDataset(_open(source, deltas, repo_id="local/e2e"), table)
    curated = _open(tmp_path / "curated", deltas, repo_id="local/e2e_curated")
    assert len(filtered) == len(curated) and filtered.num_episodes == curated.num_episodes
    keys = [*DIMS, *(f"{key}_is_pad" for key in deltas)]
    for k in range(len(filtered)):
        got, want = filtered[k], curated[k]
        for key in keys:
            assert torch.equal(got[key], want[key]), (k, key)
    for key in DIMS:
        for stat, value in curated.meta.stats[key].items():
            np.testing.assert_allclose(filtered.meta.stats[key][stat], value, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("batched", [False, True])
def test_batches_equal_items(roots, batched):
    """`__getitems__` (what a DataLoader calls) gives `[filtered[k] for k in ks]`, through lerobot's per-item path
    or the batched low-dim items (`batched_items`), padding at the new ends included."""
    from lerobot_fork.datasets.batched_items import batched_items

    source, _ = roots
    filtered = FilteredDataset(_open(source, DELTAS["act"]), _table())
    ks = [45, 0, 51, 65, 12, 40, 51]
    want = [filtered[k] for k in ks]
    with batched_items() if batched else contextlib.nullcontext():
        assert hasattr(LeRobotDataset, "__getitems__") is batched
        got = filtered.__getitems__(ks)
    for a, b in zip(want, got, strict=True):
        assert set(a) == set(b)
        for key, value in a.items():
            assert torch.equal(value, b[key]) if torch.is_tensor(value) else value == b[key], key
    assert got[0][f"{ACTION}_is_pad"].any()  # frame 5 of episode 1 (12 kept) pads at the new end
