"""lerobot-train on a FilteredDataset: no frame past keep_len reaches the policy, and action chunks that pass a new
end arrive padded (`action_is_pad`). Tiny ACT, state-only, CPU, 3 steps; then the vla_finetune recipe's data path
(its act-smoke preset) in a subprocess."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_fork.curation.train_hook import filtered_training, split_filter_args
from lerobot_fork.errors import ForkError

REPO = Path(__file__).resolve().parents[2]
FPS, CHUNK, BATCH, STEPS = 20, 10, 4, 3
DIMS = {OBS_STATE: 9, OBS_ENV_STATE: 14, ACTION: 7}
LENGTHS = (40, 38, 42, 36)
PLAN = {0: (40, 1), 1: (8, 2), 2: (42, 1), 3: (6, 1)}  # episode: (keep_len, multiplicity); failures cut
TINY_ACT = ["--policy.type=act", "--policy.device=cpu", "--policy.push_to_hub=false", "--policy.dim_model=64",
            "--policy.n_heads=2", "--policy.dim_feedforward=128", "--policy.n_encoder_layers=1",
            "--policy.n_decoder_layers=1", f"--policy.chunk_size={CHUNK}", f"--policy.n_action_steps={CHUNK}",
            f"--batch_size={BATCH}", f"--steps={STEPS}", "--num_workers=0", "--save_checkpoint=false",
            "--wandb.enable=false", "--seed=0"]


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """(dataset root, truncation table path): 4 episodes, successes whole, failures cut to 8 (x2) and 6 frames."""
    base = tmp_path_factory.mktemp("train_filtered")
    root = base / "ds"
    ds = LeRobotDataset.create(repo_id="local/tiny", fps=FPS, root=root, use_videos=False,
                               features={k: {"dtype": "float32", "shape": (d,), "names": None}
                                         for k, d in DIMS.items()})
    rng = np.random.default_rng(0)
    for length in LENGTHS:
        for _ in range(length):
            ds.add_frame({**{k: rng.normal(size=d).astype(np.float32) for k, d in DIMS.items()},
                          "task": "PickPlaceCan"})
        ds.save_episode()
    ds.finalize()
    rows = [{"episode_index": ep, "pair_id": ep // 2, "role": "failure" if ep % 2 else "success",
             "length": LENGTHS[ep], "tau_s": 5 if ep % 2 else None, "tau_f": keep if ep % 2 else None,
             "keep_len": keep, "multiplicity": mult, "score_max": 1.0 if ep % 2 else None,
             "score_median": 0.5 if ep % 2 else None, "fallback": False if ep % 2 else None, "rule": "cop_prefix",
             "config_hash": "c0ffee"} for ep, (keep, mult) in PLAN.items()]
    table = base / "table.json"
    table.write_text(json.dumps(rows))
    return root, table


def _new_ends():
    """{absolute frame index: exclusive absolute index of its episode's new end} for every kept frame."""
    starts = np.concatenate([[0], np.cumsum(LENGTHS)])
    return {int(starts[ep] + t): int(starts[ep] + keep) for ep, (keep, _) in PLAN.items() for t in range(keep)}


@pytest.fixture
def record_act_batches(monkeypatch):
    """Every batch ACT's forward receives (after lerobot-train's preprocessor)."""
    from lerobot.policies.act.modeling_act import ACTPolicy

    seen = []
    forward = ACTPolicy.forward

    def recording_forward(self, batch, *args, **kwargs):
        seen.append({k: batch[k].detach().cpu().clone() for k in ("index", ACTION, f"{ACTION}_is_pad")})
        return forward(self, batch, *args, **kwargs)

    monkeypatch.setattr(ACTPolicy, "forward", recording_forward)
    return seen


@pytest.mark.slow
def test_lerobot_train_sees_only_kept_frames_padded_at_new_ends(source, tmp_path, record_act_batches):
    from lerobot_fork.cli import main

    root, table = source
    code = main(["train-filtered", f"--filter.table={table}", "--dataset.repo_id=local/tiny",
                 f"--dataset.root={root}", f"--output_dir={tmp_path / 'out'}", *TINY_ACT])
    assert code == 0
    assert len(record_act_batches) == STEPS
    ends = _new_ends()
    crossing_new_end = 0
    for batch in record_act_batches:
        assert batch["index"].shape == (BATCH,)
        for b, index in enumerate(batch["index"].tolist()):
            assert index in ends, f"frame {index} is past its episode's keep_len"
            end = ends[index]
            want_pad = [index + j >= end for j in range(CHUNK)]
            assert batch[f"{ACTION}_is_pad"][b].tolist() == want_pad
            last = min(end - 1 - index, CHUNK - 1)  # the chunk position of the last kept frame
            for j in range(last + 1, CHUNK):  # padded positions repeat the last kept frame's action
                assert torch.equal(batch[ACTION][b, j], batch[ACTION][b, last])
            is_cut = index >= LENGTHS[0] and index < LENGTHS[0] + LENGTHS[1] or index >= sum(LENGTHS[:3])
            crossing_new_end += int(is_cut and any(want_pad))
    assert crossing_new_end > 0  # this seed's batches do include chunks cut at a new end


@pytest.mark.slow
def test_filtered_training_wires_dataset_stats_and_sampler(source, tmp_path):
    """Through the Python entry point: the session records what lerobot-train used; then both patches are undone
    (the `lerobot_train` names and lerobot's own `DatasetReader._query_hf_dataset`)."""
    from lerobot.datasets.dataset_reader import DatasetReader
    from lerobot.scripts import lerobot_train

    from lerobot_fork.curation.filter import FilteredDataset, FilteredEpisodeSampler
    from lerobot_fork.curation.train_hook import train_with_filter

    root, table = source
    originals = lerobot_train.make_train_eval_datasets, lerobot_train.EpisodeAwareSampler
    query = DatasetReader._query_hf_dataset
    assert not getattr(query, "_lerobot_fork_cached", False)
    args = ["--dataset.repo_id=local/tiny", f"--dataset.root={root}", f"--output_dir={tmp_path / 'out'}",
            *[a for a in TINY_ACT if not a.startswith("--steps")], "--steps=1"]
    session = train_with_filter(args, table, drop_n_last_frames=5)
    data = session.train_dataset
    assert isinstance(data, FilteredDataset) and session.eval_dataset is None
    assert len(data) == 40 + 2 * 8 + 42 + 6 and data.num_episodes == 5
    assert len(session.samplers) == 1 and isinstance(session.samplers[0], FilteredEpisodeSampler)
    # every copy (40, 8, 8, 42, 6 frames) loses its last 5 frames as chunk starts
    assert session.samplers[0].shuffle and len(session.samplers[0]) == len(data) - 5 * 5
    assert int(data.meta.stats[ACTION]["count"][0]) == len(data)
    assert (lerobot_train.make_train_eval_datasets, lerobot_train.EpisodeAwareSampler) == originals
    assert DatasetReader._query_hf_dataset is query


def test_filtered_training_checks_options_before_training(source):
    _, table = source
    with pytest.raises(ForkError, match="missing must be one of"), filtered_training(table, missing="sometimes"):
        pass
    with pytest.raises(ForkError, match="drop_n_last_frames must be"), filtered_training(table, drop_n_last_frames=-1):
        pass
    with pytest.raises(ForkError, match="no such truncation table"), \
            filtered_training(Path(table).with_name("absent.json")):
        pass


def test_split_filter_args():
    options, rest = split_filter_args(["--filter.table=t.json", "--policy.type=act", "--filter.stats", "source"])
    assert options == {"table": "t.json", "stats": "source"} and rest == ["--policy.type=act"]
    with pytest.raises(ForkError, match="unknown option --filter.tabel"):
        split_filter_args(["--filter.tabel=t.json"])
    with pytest.raises(ForkError, match="needs a value"):
        split_filter_args(["--filter.table"])


def test_cli_requires_a_table(capsys):
    from lerobot_fork.cli import main

    assert main(["train-filtered", "--policy.type=act"]) == 2
    assert "--filter.table=PATH is required" in capsys.readouterr().err
    assert main(["train-filtered", "--filter.table=t.json", "--filter.drop_n_last_frames=all"]) == 2
    assert "--filter.drop_n_last_frames must be an integer" in capsys.readouterr().err


def test_docstring_examples():
    import doctest

    from lerobot_fork.curation import train_hook

    result = doctest.testmod(train_hook)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.slow
def test_vla_finetune_recipe_smoke(source, tmp_path):
    """The recipe script, act-smoke preset (VLA weights are not available here), in a subprocess."""
    root, table = source
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}
    run = subprocess.run([sys.executable, str(REPO / "recipes" / "vla_finetune" / "finetune.py"),
                          "--policy", "act-smoke", "--repo-id", "local/tiny", "--dataset-root", str(root),
                          "--table", str(table), "--output-dir", str(tmp_path / "out"), "--steps", "2",
                          "--", "--log_freq=1"],
                         capture_output=True, text=True, env=env, timeout=300, check=False)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "trained on 104 of 156 frames (5 episode copies of 4 episodes)" in run.stdout
    assert "lerobot-fork train-filtered --filter.table=" in run.stdout


def test_table_fixture_is_what_the_filter_reads(source):
    from lerobot_fork.curation.filter import load_truncation_table

    table = load_truncation_table(source[1])
    assert isinstance(table, pd.DataFrame) and table["keep_len"].tolist() == [40, 8, 42, 6]
