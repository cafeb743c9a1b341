import json

import pytest

from lerobot_fork.data import CAN_PAIRED_SAMPLE
from lerobot_fork.experiments import lowdim_sweep
from lerobot_fork.experiments.lowdim_sweep import SweepConfig, run_sweep


def _recipe():
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("sweep_recipe", Path(__file__).parents[2] / "recipes/lowdim_can/sweep.py")
    recipe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(recipe)
    return recipe


@pytest.fixture(scope="module")
def can_sample(tmp_path_factory):
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    root = tmp_path_factory.mktemp("can") / "sample"
    convert_robomimic(CAN_PAIRED_SAMPLE, "local/can_sample", root)
    return root


@pytest.mark.slow
def test_smoke_sweep_then_resume_after_a_kill(can_sample, tmp_path, monkeypatch):
    preset = {**_recipe().PRESETS["smoke"], "rollouts": 1, "horizon": 20}
    cfg = SweepConfig(repo_id="local/can_sample", root=str(can_sample), out=str(tmp_path / "sweep"),
                      train_pairs=(3,), **preset)
    runs = run_sweep(cfg, log=lambda *_: None)
    assert sorted(runs.method) == ["BC-success", "CoP-prefix"]
    out = tmp_path / "sweep"
    first = json.loads((out / "runs" / "n3_s0_BC-success" / "result.json").read_text())
    assert first["config"]["steps"] == 4 and first["lerobot_fork_version"] and first["curated"]["dataset_sha256"]
    assert len(first["train_pair_ids"]) == 3 and len(first["learning_curve"]) == 2
    assert first["environment"]["packages"]["mujoco"] and first["environment"]["packages"]["torch"]
    for name in ("results.md", "paired.csv", "fig1_success_per_method.png", "learning_curve.png"):
        assert (out / name).stat().st_size > 0
    ck = out / "runs" / "n3_s0_BC-success" / "train" / "checkpoints"
    assert sorted(d.name for d in ck.iterdir() if d.name.isdigit()) == ["000004"]  # the curve's: evaluated, removed

    # kill: the CoP run lost its result; resuming retrains only that run and keeps the finished one
    (out / "runs" / "n3_s0_CoP-prefix" / "result.json").unlink()
    trained = []
    real_train = lowdim_sweep._train
    monkeypatch.setattr(lowdim_sweep, "_train", lambda c, d, r, o, s, f: trained.append(r) or real_train(c, d, r, o, s, f))
    run_sweep(cfg, log=lambda *_: None)
    assert trained == ["local/n3_s0_CoP-prefix"]
    assert json.loads((out / "runs" / "n3_s0_BC-success" / "result.json").read_text()) == first


@pytest.mark.slow
def test_kept_checkpoints_are_the_monitors_early_policies(can_sample, tmp_path):
    from lerobot_fork.errors import ForkError
    from lerobot_fork.experiments.monitor_eval import MonitorEvalConfig, policy_name, policy_path

    cfg = SweepConfig(repo_id="local/can_sample", root=str(can_sample), out=str(tmp_path / "sweep"), train_pairs=(3,),
                      **{**_recipe().PRESETS["smoke"], "methods": ("BC-success",), "rollouts": 1, "horizon": 10, "keep_checkpoints": True})
    run_sweep(cfg, log=lambda *_: None)
    ck = tmp_path / "sweep" / "runs" / "n3_s0_BC-success" / "train" / "checkpoints"
    assert sorted(d.name for d in ck.iterdir() if d.name.isdigit()) == ["000002", "000004"]
    mon = MonitorEvalConfig(sweep=cfg.out, repo_id=cfg.repo_id, root=cfg.root, out=str(tmp_path / "ev"), train_pairs=3)
    assert policy_path(mon, 0, "BC-success@2") == ck / "000002" / "pretrained_model"
    assert policy_path(mon, 0, "BC-success") == ck / "000004" / "pretrained_model"
    assert policy_name(mon, 0, "BC-success@2") == "n3_s0_BC-success@2"
    with pytest.raises(ForkError, match="no checkpoint at step '3'"):
        policy_path(mon, 0, "BC-success@3")


def test_resume_refuses_a_different_config(tmp_path):
    from lerobot_fork.errors import ForkError

    a = SweepConfig(repo_id="local/x", root=str(tmp_path / "data"), out=str(tmp_path / "sweep"), steps=10)
    out = tmp_path / "sweep"
    out.mkdir()
    (out / "sweep_config.json").write_text(json.dumps(json.loads(json.dumps(__import__("dataclasses").asdict(a)))))
    with pytest.raises(ForkError, match=r"another config \(differs in \['steps'\]\)"):
        run_sweep(SweepConfig(repo_id="local/x", root=str(tmp_path / "data"), out=str(out), steps=20))


def _record(rid, method, seed, success):
    return {"run_id": rid, "method": method, "split_seed": seed, "train_pairs": 80, "success": success,
            "rollouts": 50, "curated": {"kept_fraction_of_failed": 0.4}}


def test_read_runs_reads_both_layouts_and_refuses_a_run_recorded_twice(tmp_path):
    from lerobot_fork.errors import ForkError
    from lerobot_fork.experiments.lowdim_sweep import collect_runs, read_runs

    runs = tmp_path / "runs"
    (runs / "n80_s1_A").mkdir(parents=True)
    (runs / "n80_s1_A" / "result.json").write_text(json.dumps(_record("n80_s1_A", "A", 1, 0.9)))  # a live sweep
    (runs / "n80_s2_A").mkdir()
    (runs / "n80_s2_A" / "result.partial").write_text("{")  # an unfinished run: not a record
    (runs / "n80_s0_A.json").write_text(json.dumps(_record("n80_s0_A", "A", 0, 0.8)))  # a committed folder
    assert [r["run_id"] for r in read_runs(tmp_path)] == ["n80_s0_A", "n80_s1_A"]
    frame = collect_runs(tmp_path)
    assert list(frame.success) == [0.8, 0.9] and list(frame.kept_fraction_of_failed) == [0.4, 0.4]
    assert read_runs(tmp_path / "empty") == [] and collect_runs(tmp_path / "empty").empty
    (runs / "n80_s1_A.json").write_text(json.dumps(_record("n80_s1_A", "A", 1, 0.9)))
    with pytest.raises(ForkError, match="n80_s1_A is recorded twice"):
        read_runs(tmp_path)


def test_data_efficiency_preset_mines_each_cop_method_with_its_own_rule(can_sample, tmp_path, monkeypatch):
    """cpu-data-efficiency: CoP-prefix and CoP+16 with the default detector (auto, its own alignment),
    CoP-prefix-paper with the paper's rule and time alignment; 6 methods x 5 split seeds x 20 / 50 pairs."""
    import lerobot_fork.curation.curate as curate_module

    preset = _recipe().PRESETS["cpu-data-efficiency"]
    cfg = SweepConfig(repo_id="local/can_sample", root=str(can_sample), out=str(tmp_path / "sweep"), **preset)
    assert len(cfg.methods) * len(cfg.split_seeds) * len(cfg.train_pairs) == 60
    seen = {}

    class Stop(Exception):
        pass

    def fake_curate(repo_id, root, out_id, out_root, config, **kwargs):
        config.miner()  # a valid detector config (auto has no align knob: None leaves it alone)
        seen[config.rule if config.preset == "auto" else "paper"] = (config.preset, config.align)
        raise Stop

    monkeypatch.setattr(curate_module, "curate", fake_curate)
    for method in ("CoP-prefix", "CoP-prefix-paper", "CoP+16"):
        with pytest.raises(Stop):
            lowdim_sweep.run_one(cfg, 3, 0, method)
    assert seen == {"cop_prefix": ("auto", None), "late+16": ("auto", None), "paper": ("paper", "time")}
    assert ("CoP-prefix", "CoP-prefix-paper") in lowdim_sweep.sweep_comparisons(cfg.methods)
