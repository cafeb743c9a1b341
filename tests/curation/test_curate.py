import hashlib
import json

import numpy as np
import pandas as pd
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.cli import main as cli_main
from lerobot_fork.core import get_preset, mine_pair
from lerobot_fork.core.quaternions import continuous_quaternions
from lerobot_fork.core.rules import RULES
from lerobot_fork.curation.curate import CurateConfig, curate
from lerobot_fork.curation.observations import quaternion_columns
from lerobot_fork.errors import ForkError


def _tree_digest(root):
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def _columns(root, repo_id):
    ds = LeRobotDataset(repo_id, root=root)
    hf = ds.hf_dataset.with_format("numpy")
    ranges = list(zip(ds.meta.episodes["dataset_from_index"], ds.meta.episodes["dataset_to_index"]))
    obs = np.concatenate([hf["observation.state"], hf["observation.environment_state"]], 1)
    return ds, [obs[a:b] for a, b in ranges], [hf["action"][a:b] for a, b in ranges]


@pytest.mark.parametrize("rule", [*RULES, "late+16"])
def test_every_rule_end_to_end(planted_dataset, tmp_path, rule):
    hdf5, root, repo = planted_dataset(5)
    before = _tree_digest(root), hashlib.sha256(hdf5.read_bytes()).hexdigest()
    out = tmp_path / f"out_{rule}"
    res = curate(repo, root, "local/out", out, CurateConfig(rule=rule), progress=False)
    assert (_tree_digest(root), hashlib.sha256(hdf5.read_bytes()).hexdigest()) == before  # input untouched
    table = pd.read_parquet(out / "meta" / "lerobot_fork_truncation.parquet")
    pd.testing.assert_frame_equal(table, pd.read_parquet(out / "report" / "truncation.parquet"))
    assert len(table) == 10 and set(table.role) == {"success", "failure"}
    cur = LeRobotDataset("local/out", root=out)
    assert cur.meta.total_episodes == table.multiplicity.sum()
    assert cur.meta.total_frames == (table.keep_len * table.multiplicity).sum()
    assert res.summary["frames_out"] == cur.meta.total_frames
    for name in ("fork_time_hist.png", "score_curves.png", "summary.md", "forks.csv"):
        assert (out / "report" / name).stat().st_size > 0


def test_metadata_equals_core_and_frames_are_prefixes(planted_dataset, tmp_path):
    hdf5, root, repo = planted_dataset(4)
    out = tmp_path / "out"
    curate(repo, root, "local/out", out, CurateConfig(rule="cop_prefix", preset="paper", align="dtw"), progress=False)
    table = pd.read_parquet(out / "meta" / "lerobot_fork_truncation.parquet")
    ds, obs, act = _columns(root, repo)
    _, cobs, cact = _columns(out, "local/out")
    starts = quaternion_columns(ds, json.loads((root / "meta" / "lerobot_fork.json").read_text()))
    assert starts == [3, 12, 19]  # robot0_eef_quat, object to-eef quat, object quat (robosuite 1.5 order)
    mined = [continuous_quaternions(o, starts) for o in obs]
    cfg = get_preset("paper").replace(align="dtw")
    side = json.loads((out / "meta" / "lerobot_fork.json").read_text())["episodes"]
    for pid, group in table.groupby("pair_id"):
        s = int(group[group.role == "success"].episode_index.iloc[0])
        f = int(group[group.role == "failure"].episode_index.iloc[0])
        fork = mine_pair(mined[s], act[s], mined[f], act[f], cfg)
        row = group[group.role == "failure"].iloc[0]
        assert (row.tau_s, row.tau_f, row.keep_len) == (fork.tau_s, fork.tau_f, fork.keep_len)
        assert row.config_hash == cfg.hash()
        new = [r["episode_index"] for r in side if r["source_episode_index"] == f]
        assert len(new) == 1
        np.testing.assert_allclose(cobs[new[0]], obs[f][: fork.keep_len], rtol=1e-6)
        np.testing.assert_allclose(cact[new[0]], act[f][: fork.keep_len], rtol=1e-6)


def test_same_input_config_seed_give_identical_metadata(planted_dataset, tmp_path):
    _, root, repo = planted_dataset(4)
    outs = []
    for name in ("a", "b"):
        curate(repo, root, "local/o", tmp_path / name, CurateConfig(rule="shuffled_prefix", seed=3), progress=False)
        outs.append((tmp_path / name / "meta" / "lerobot_fork_truncation.json").read_text())
    assert outs[0] == outs[1]
    curate(repo, root, "local/o", tmp_path / "c", CurateConfig(rule="shuffled_prefix", seed=4), progress=False)
    # a different seed may permute differently; the table must still be valid JSON with the same episodes
    other = json.loads((tmp_path / "c" / "meta" / "lerobot_fork_truncation.json").read_text())
    assert [r["episode_index"] for r in other] == [r["episode_index"] for r in json.loads(outs[0])]


def test_existing_output_refused_without_overwrite(planted_dataset, tmp_path):
    _, root, repo = planted_dataset(3)
    out = tmp_path / "out"
    curate(repo, root, "local/o", out, progress=False)
    with pytest.raises(ForkError, match="exists"):
        curate(repo, root, "local/o", out, progress=False)
    curate(repo, root, "local/o", out, CurateConfig(rule="bc_all"), overwrite=True, progress=False)
    assert pd.read_parquet(out / "meta" / "lerobot_fork_truncation.parquet").rule.iloc[0] == "bc_all"


def test_interrupted_write_leaves_no_output(planted_dataset, tmp_path, monkeypatch):
    from lerobot_fork.curation import report

    _, root, repo = planted_dataset(3)

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_report", boom)
    with pytest.raises(KeyboardInterrupt):
        curate(repo, root, "local/o", tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out")] == []


def test_short_pair_is_an_error_or_a_listed_skip(planted_dataset, tmp_path):
    _, root, repo = planted_dataset(4, short_pair=2)
    with pytest.raises(ForkError, match=r"pair 2 .*failure has 15 frames"):  # the paper's chunk + future = 20
        curate(repo, root, "local/o", tmp_path / "out", CurateConfig(preset="paper"), progress=False)
    assert not (tmp_path / "out").exists()
    res = curate(repo, root, "local/o", tmp_path / "out", CurateConfig(preset="paper", on_bad_pair="skip"),
                 progress=False)
    assert res.summary["skipped_pairs"] and res.summary["skipped_pairs"][0]["pair_id"] == 2
    assert "pair 2" in (tmp_path / "out" / "report" / "summary.md").read_text()


def test_train_pairs_hold_out_the_rest(planted_dataset, tmp_path):
    _, root, repo = planted_dataset(4)
    res = curate(repo, root, "local/o", tmp_path / "out", CurateConfig(train_pairs=(0, 2)), progress=False)
    held = res.table[res.table.pair_id.isin([1, 3])]
    assert (held.multiplicity == 0).all() and set(held.split) == {"held_out"}
    assert res.summary["train_pairs"] == 2


def test_cli_curate_and_robomimic_format(planted_dataset, tmp_path, capsys):
    import h5py

    _, root, repo = planted_dataset(3)
    out = tmp_path / "out"
    rc = cli_main(["curate", "--repo-id", repo, "--root", str(root), "--output-repo-id", "local/o",
                   "--output-root", str(out), "--format", "robomimic", "--no-report"])
    assert rc == 0 and "kept fraction" in capsys.readouterr().out
    table = pd.read_parquet(out / "meta" / "lerobot_fork_truncation.parquet")
    with h5py.File(out / "robomimic" / "curated.hdf5") as f:
        cop = [n.decode() for n in f["mask/cop_prefix"][:]]
        assert len(cop) == 6 and "bc_success" in f["mask"] and "late+16" in f["mask"]
        for r in table[table.role == "failure"].itertuples():
            source = lambda n: f[f"data/{n}"].attrs.get("lerobot_fork_source_demo", n)
            name = next(n for n in cop if source(n) == f"demo_{r.episode_index}")
            assert f[f"data/{name}/actions"].shape[0] == r.keep_len
    rc = cli_main(["curate", "--repo-id", repo, "--root", str(root), "--output-repo-id", "local/o",
                   "--output-root", str(out)])
    assert rc == 2 and "exists" in capsys.readouterr().err
