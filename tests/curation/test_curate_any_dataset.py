"""`curate` on LeRobotDatasets written with lerobot's own API (no converter, no sidecar): labels, pairing, roles,
miner knobs, repo-id resolution, video output, and what lerobot's own tools make of the result."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.cli import main as cli_main
from lerobot_fork.core import get_preset, mine_pairs
from lerobot_fork.curation.curate import CurateConfig, curate
from lerobot_fork.errors import ForkError
from lerobot_fork.testing import write_plain_lerobot_dataset

REPO = "local/plain"


@pytest.fixture(scope="module")
def state_only(tmp_path_factory):
    root = tmp_path_factory.mktemp("state") / "plain"
    return root, write_plain_lerobot_dataset(root, REPO, pairs=5, seed=3)


@pytest.fixture(scope="module")
def with_video(tmp_path_factory):
    root = tmp_path_factory.mktemp("video") / "plain"
    return root, write_plain_lerobot_dataset(root, REPO, pairs=3, seed=4, video=True)


def _arrays(root):
    ds = LeRobotDataset(REPO, root=root, video_backend="pyav")
    hf = ds.hf_dataset.with_format("numpy")
    obs = np.concatenate([hf["observation.state"], hf["observation.environment_state"]], 1).astype(np.float64)
    act = np.asarray(hf["action"], np.float64)
    ranges = list(zip(ds.meta.episodes["dataset_from_index"], ds.meta.episodes["dataset_to_index"]))
    return ds, [obs[a:b] for a, b in ranges], [act[a:b] for a, b in ranges]


def test_forks_equal_the_core_and_output_loads(state_only, tmp_path):
    root, truth = state_only
    out = tmp_path / "out"
    res = curate(REPO, root, "local/out", out, CurateConfig(preset="paper"), progress=False)
    table = res.table
    assert res.summary["labels"]["source"] == "next.success"
    assert res.summary["pairing"] == "initial states"
    pairs = [(int(r.pair_id), int(r.episode_index)) for r in table.itertuples() if r.role == "failure"]
    assert {f: truth["pair_id"][f] for _, f in pairs} == {f: truth["pair_id"][f] for f in truth["forks"]}
    _, obs, act = _arrays(root)
    succ = {int(r.pair_id): int(r.episode_index) for r in table.itertuples() if r.role == "success"}
    batch = mine_pairs([(obs[succ[p]], act[succ[p]], obs[f], act[f]) for p, f in pairs], get_preset("paper"),
                       [p for p, _ in pairs])
    for k, (p, f) in enumerate(pairs):
        row = table[table.episode_index == f].iloc[0]
        assert (row.tau_f, row.keep_len) == (batch[k].tau_f, batch[k].keep_len)
    cur = LeRobotDataset("local/out", root=out, video_backend="pyav")
    assert cur.meta.total_frames == int((table.keep_len * table.multiplicity).sum())
    _, cobs, _ = _arrays_as(out, "local/out")
    for k, r in enumerate(table[table.multiplicity > 0].itertuples()):
        np.testing.assert_array_equal(cobs[k], obs[int(r.episode_index)][:int(r.keep_len)])
    record = json.loads((out / "meta" / "lerobot_fork_curation.json").read_text())
    assert record["labels"]["source"] == "next.success" and record["roles"]["discrete_action_names"] == ["gripper"]
    assert [e["source_episode_index"] for e in record["episodes"]] == table[table.multiplicity > 0].episode_index.tolist()
    assert not (out / "meta" / "lerobot_fork.json").exists()  # no converter sidecar invented


def _arrays_as(root, repo):
    ds = LeRobotDataset(repo, root=root, video_backend="pyav")
    hf = ds.hf_dataset.with_format("numpy")
    obs = np.concatenate([hf["observation.state"], hf["observation.environment_state"]], 1).astype(np.float64)
    ranges = list(zip(ds.meta.episodes["dataset_from_index"], ds.meta.episodes["dataset_to_index"]))
    return ds, [obs[a:b] for a, b in ranges], None


def test_pairing_by_stored_ids_from_a_labels_file(state_only, tmp_path):
    root, truth = state_only
    path = tmp_path / "labels.csv"
    eps = sorted(truth["success"])
    # pair ids that initial states would not give: each success with the failure of the NEXT pair
    n = len(eps) // 2
    ids = {e: (truth["pair_id"][e] if truth["success"][e] else (truth["pair_id"][e] + 1) % n) for e in eps}
    pd.DataFrame({"episode_index": eps, "success": [truth["success"][e] for e in eps],
                  "pair_id": [ids[e] for e in eps]}).to_csv(path, index=False)
    res = curate(REPO, root, "local/out", tmp_path / "out", CurateConfig(labels=str(path)), progress=False)
    assert res.summary["pairing"] == "stored pair ids"
    assert res.summary["labels"]["source"] == "labels file labels.csv"
    assert res.summary["labels"]["checked"] == ["next.success"]
    assert {int(r.episode_index): int(r.pair_id) for r in res.table.itertuples()} == ids


def test_nearest_pairing_without_exact_resets(tmp_path):
    root = tmp_path / "noisy"
    truth = write_plain_lerobot_dataset(root, REPO, pairs=4, seed=5, init_noise=0.01)
    res = curate(REPO, root, "local/out", tmp_path / "out", CurateConfig(pairing="nearest"), progress=False)
    fail = res.table[res.table.role == "failure"]
    assert res.summary["pairing"] == "nearest initial state"
    assert (fail.init_distance > 0).all() and len(fail) == 4
    succ_of = {int(r.pair_id): int(r.episode_index) for r in res.table.itertuples() if r.role == "success"}
    assert all(truth["pair_id"][succ_of[int(r.pair_id)]] == truth["pair_id"][int(r.episode_index)]
               for r in fail.itertuples())
    # a threshold between the distances: the far failures are listed as unpaired, with the reason
    cut = float(np.median(fail.init_distance))
    res = curate(REPO, root, "local/out", tmp_path / "out2", CurateConfig(pairing="nearest", max_pair_distance=cut),
                 progress=False)
    far = [u for u in res.summary["unpaired"] if u["role"] == "failure"]
    assert len(far) == int((fail.init_distance > cut).sum()) >= 1 and all(f"> {cut:g}" in u["reason"] for u in far)


def test_nearest_pairing_shares_a_success(state_only, tmp_path):
    root, truth = state_only
    flipped = dict(truth["success"])
    flipped[2] = False  # pair 1's success relabelled: pair 1 has two failures and no success
    path = tmp_path / "labels.json"
    path.write_text(json.dumps([{"episode_index": e, "success": v} for e, v in flipped.items()]))
    res = curate(REPO, root, "local/out", tmp_path / "out", CurateConfig(labels=str(path), pairing="nearest",
                                                                         max_pair_distance=1e9), progress=False)
    shared = res.table[res.table.pair_ids.fillna("").str.contains(",")]
    assert len(shared) >= 1 and set(shared.role) == {"success"}
    assert LeRobotDataset("local/out", root=tmp_path / "out", video_backend="pyav").meta.total_episodes == \
        int(res.table.multiplicity.sum())


def test_miner_knobs_and_the_short_pair_error(tmp_path):
    root = tmp_path / "long"
    write_plain_lerobot_dataset(root, REPO, pairs=2, seed=6, lengths=(140, 160))
    res = curate(REPO, root, "local/out", tmp_path / "out", CurateConfig(preset="paper", chunk=50, future=12, min_prefix=20),
                 progress=False)
    assert res.summary["miner"]["chunk"] == 50 and res.summary["miner"]["min_prefix"] == 20
    assert res.summary["config_hash"] == get_preset("paper", chunk=50, future=12, min_prefix=20).hash()
    assert res.summary["config_hash"] != get_preset("paper").hash()
    assert (res.table[res.table.role == "failure"].keep_len >= 20).all()
    with pytest.raises(ForkError, match="fewer than chunk \\+ future = 212"):
        curate(REPO, root, "local/out", tmp_path / "out2", CurateConfig(preset="paper", chunk=200),
               progress=False)


def test_cli_errors_are_one_line(state_only, tmp_path, capsys):
    root, _ = state_only
    base = ["curate", "--repo-id", REPO, "--root", str(root), "--output-repo-id", "local/o"]
    assert cli_main([*base, "--output-root", str(tmp_path / "o1"), "--success-from", "next.reward"]) != 0
    assert "--success-from next.reward: that source does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # refused by argparse, before the dataset is read
        cli_main([*base, "--output-root", str(tmp_path / "o2"), "--rule", "late+abc"])
    assert "argument --rule: unknown rule 'late+abc'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli_main([*base, "--output-root", str(tmp_path / "o3"), "--chunk", "0"])
    assert not any(p.name.startswith(("o1", "o2", "o3", ".o")) for p in tmp_path.iterdir())


def test_no_labels_error_from_the_cli(tmp_path, capsys):
    root = tmp_path / "unlabelled"
    write_plain_lerobot_dataset(root, REPO, pairs=1, labels=None)
    code = cli_main(["curate", "--repo-id", REPO, "--root", str(root), "--output-repo-id", "local/o",
                     "--output-root", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code != 0 and "no outcome labels" in err and "--labels FILE" in err and not (tmp_path / "o").exists()


def test_repo_id_alone_resolves_in_lerobots_cache(state_only, tmp_path, monkeypatch, capsys):
    import shutil

    from lerobot.utils import constants

    root, _ = state_only
    home = tmp_path / "home"
    shutil.copytree(root, home / "someone" / "plain")
    monkeypatch.setattr(constants, "HF_LEROBOT_HOME", home)
    monkeypatch.setattr(constants, "HF_LEROBOT_HUB_CACHE", home / "hub")
    res = curate("someone/plain", None, "local/out", tmp_path / "out", CurateConfig(), progress=False)
    assert res.summary["source"]["root"] == str((home / "someone" / "plain").resolve())
    code = cli_main(["curate", "--repo-id", "someone/missing", "--output-repo-id", "local/o", "--output-root",
                     str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code != 0 and "'someone/missing'" in err and str(home / "someone" / "missing") in err and "offline" in err


def test_video_dataset_cut_in_the_files(with_video, tmp_path):
    from lerobot.datasets.video_utils import decode_video_frames

    root, _truth = with_video
    out = tmp_path / "out"
    res = curate(REPO, root, "local/out", out, CurateConfig(), progress=False)
    src = LeRobotDataset(REPO, root=root, video_backend="pyav")
    cur = LeRobotDataset("local/out", root=out, video_backend="pyav")
    key = "observation.images.top"
    kept = res.table[res.table.multiplicity > 0]
    assert cur.meta.video_keys == [key] and cur.meta.total_episodes == len(kept)
    cut = kept[kept.keep_len < kept.length]
    assert len(cut) >= 1  # some failures were truncated
    for new, r in enumerate(kept.itertuples()):
        ep, keep = int(r.episode_index), int(r.keep_len)

        def frames(ds, e, n):
            meta = ds.meta.episodes[e]
            path = ds.root / ds.meta.get_video_file_path(e, key)
            ts = [meta[f"videos/{key}/from_timestamp"] + t / ds.fps for t in range(n)]
            return decode_video_frames(path, ts, 1e-4, backend="pyav"), meta

        got, meta = frames(cur, new, keep)
        want, _ = frames(src, ep, keep)
        assert np.array_equal(got.numpy(), want.numpy())
        assert meta[f"videos/{key}/to_timestamp"] - meta[f"videos/{key}/from_timestamp"] == pytest.approx(keep / cur.fps)
    item = cur[len(cur) - 1]  # lerobot's own item path decodes the last kept frame
    assert item[key].shape == (3, 24, 32)
    total = sum(_frames_in(p) for p in (out / "videos").rglob("*.mp4"))
    assert total == int(kept.drop_duplicates("episode_index").keep_len.sum())  # post-fork frames are not in the files


def test_image_dataset(tmp_path):
    root = tmp_path / "img"
    write_plain_lerobot_dataset(root, REPO, pairs=2, seed=7, image=True)
    res = curate(REPO, root, "local/out", tmp_path / "out", CurateConfig(), progress=False)
    src = LeRobotDataset(REPO, root=root, video_backend="pyav")
    cur = LeRobotDataset("local/out", root=tmp_path / "out", video_backend="pyav")
    assert cur.meta.features["observation.images.top"]["dtype"] == "image"
    kept = res.table[res.table.multiplicity > 0]
    k = 0
    for r in kept.itertuples():
        start = int(src.meta.episodes["dataset_from_index"][int(r.episode_index)])
        for t in (0, int(r.keep_len) - 1):
            np.testing.assert_array_equal(cur[k + t]["observation.images.top"].numpy(),
                                          src[start + t]["observation.images.top"].numpy())
        k += int(r.keep_len)
    assert k == len(cur)


def _frames_in(path):
    import av

    with av.open(str(path)) as c:
        return sum(1 for _ in c.decode(video=0))


@pytest.mark.slow
def test_curated_video_dataset_trains_in_lerobot_train_and_filters(with_video, tmp_path):
    root, _ = with_video
    out = tmp_path / "out"
    curate(REPO, root, "local/out", out, CurateConfig(), progress=False)
    exe = Path(sys.executable).with_name("lerobot-train")
    cmd = [str(exe), "--dataset.repo_id=local/out", f"--dataset.root={out}", "--policy.type=act",
           "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.dim_model=32", "--policy.n_heads=2",
           "--policy.dim_feedforward=64", "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1",
           "--policy.chunk_size=5", "--policy.n_action_steps=5", "--policy.pretrained_backbone_weights=null",
           "--batch_size=2", "--steps=2", "--num_workers=0", "--save_checkpoint=false", "--wandb.enable=false",
           "--dataset.video_backend=pyav", f"--output_dir={tmp_path / 'train'}"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "step:2" in (proc.stdout + proc.stderr).replace(" ", "") or "End of training" in proc.stdout + proc.stderr
    # the drop-in filter reads the SOURCE with the table and yields the same kept frames
    from lerobot_fork.curation.filter import FilteredDataset, load_truncation_table

    table = load_truncation_table(out / "meta" / "lerobot_fork_truncation.parquet")
    view = FilteredDataset(LeRobotDataset(REPO, root=root, video_backend="pyav"), table)
    cur = LeRobotDataset("local/out", root=out, video_backend="pyav")
    assert len(view) == len(cur)
    for k in (0, len(view) // 2, len(view) - 1):
        np.testing.assert_array_equal(view[k]["observation.state"].numpy(), cur[k]["observation.state"].numpy())
        np.testing.assert_array_equal(view[k]["observation.images.top"].numpy(), cur[k]["observation.images.top"].numpy())


def test_push_to_hub_goes_through_lerobot(state_only, tmp_path, monkeypatch):
    """The hub cannot be reached here: lerobot's push_to_hub runs with the hub client stubbed at its boundary."""
    import lerobot.datasets.lerobot_dataset as lds

    from lerobot_fork.datasets import source

    root, _ = state_only
    calls = []

    class FakeApi:
        def create_repo(self, **kw):
            calls.append(("create_repo", kw["repo_id"], kw["repo_type"]))

        def upload_folder(self, **kw):
            calls.append(("upload_folder", kw["repo_id"], sorted(p.name for p in Path(kw["folder_path"]).iterdir())))

        def delete_tag(self, repo_id, **kw):
            calls.append(("delete_tag", repo_id))

        def create_tag(self, repo_id, **kw):
            calls.append(("create_tag", repo_id, kw["tag"]))

    class FakeCard:
        def push_to_hub(self, **kw):
            calls.append(("card", kw["repo_id"]))

    monkeypatch.setattr(lds, "HfApi", FakeApi)
    monkeypatch.setattr(lds, "create_lerobot_dataset_card", lambda **kw: FakeCard())
    with pytest.raises(ForkError, match="offline"):  # the default here: offline, refused after writing
        curate(REPO, root, "someone/curated", tmp_path / "o1", CurateConfig(), progress=False, push_to_hub=True)
    assert (tmp_path / "o1" / "meta" / "info.json").is_file() and not calls
    monkeypatch.setattr(source, "hub_offline", lambda: False)
    curate(REPO, root, "someone/curated", tmp_path / "o2", CurateConfig(), progress=False, push_to_hub=True)
    assert calls[0] == ("create_repo", "someone/curated", "dataset")
    assert calls[1][0] == "upload_folder" and {"data", "meta", "report"} <= set(calls[1][2])
    assert calls[2] == ("card", "someone/curated") and calls[-1][::2] == ("create_tag", "v3.0")
