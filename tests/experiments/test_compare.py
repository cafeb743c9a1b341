"""recipes/lowdim_can/compare.py: merging sweeps run on the same splits."""

import dataclasses
import importlib.util
import json
from pathlib import Path

import pytest
from scipy import stats

from lerobot_fork.errors import ForkError
from lerobot_fork.experiments.lowdim_sweep import SweepConfig

ROOT = Path(__file__).resolve().parents[2]


def _compare():
    spec = importlib.util.spec_from_file_location("compare", ROOT / "recipes" / "lowdim_can" / "compare.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fake_sweep(folder: Path, results: dict, sha="abc", flat=False, **changes):
    """flat: runs/<id>.json as in a committed results folder, else runs/<id>/result.json as a live sweep writes."""
    cfg = SweepConfig(**{"repo_id": "local/x", "root": "data", "out": str(folder), "methods": tuple(results),
                         **changes})
    (folder / "runs").mkdir(parents=True)
    (folder / "sweep_config.json").write_text(json.dumps(dataclasses.asdict(cfg)))
    for method, successes in results.items():
        for seed, s in enumerate(successes):
            rid = f"n80_s{seed}_{method}"
            path = folder / "runs" / (f"{rid}.json" if flat else f"{rid}/result.json")
            path.parent.mkdir(exist_ok=True)
            path.write_text(json.dumps({
                "run_id": rid, "method": method, "split_seed": seed, "train_pairs": 80, "success": s,
                "rollouts": 50, "source_dataset_sha256": sha}))


def test_merge_renames_and_pairs_by_seed(tmp_path):
    fake_sweep(tmp_path / "main", {"BC-all": [0.4, 0.5, 0.6], "CoP-prefix": [0.8, 0.9, 0.7]})
    fake_sweep(tmp_path / "extra", {"CoP-prefix": [0.9, 0.95, 0.9]}, preset="action_onset_can", align="dtw")
    _compare().main([str(tmp_path / "main"), f"{tmp_path / 'extra'}=CoP-prefix[aoc]", "--out", str(tmp_path / "c")])
    text = (tmp_path / "c" / "results.md").read_text()
    assert "CoP-prefix[aoc]" in text and (tmp_path / "c" / "fig1_success_per_method.png").exists()
    p = stats.ttest_rel([0.9, 0.95, 0.9], [0.4, 0.5, 0.6]).pvalue
    assert f"{p:.3f}" in text


def test_merge_reads_committed_results_folders(tmp_path):
    fake_sweep(tmp_path / "main", {"BC-all": [0.4, 0.5, 0.6]}, flat=True)
    fake_sweep(tmp_path / "extra", {"CoP-prefix": [0.9, 0.95, 0.9]}, preset="action_onset_can")
    _compare().main([str(tmp_path / "main"), f"{tmp_path / 'extra'}=CoP", "--out", str(tmp_path / "c")])
    p = stats.ttest_rel([0.9, 0.95, 0.9], [0.4, 0.5, 0.6]).pvalue
    assert f"| CoP - BC-all | 3 | 0.917 | 0.500 | 0.417 | {p:.3f} |" in (tmp_path / "c" / "results.md").read_text()


def test_merge_refuses_sweeps_that_are_not_paired(tmp_path):
    fake_sweep(tmp_path / "main", {"BC-all": [0.4, 0.5]})
    fake_sweep(tmp_path / "other", {"CoP-prefix": [0.9, 0.9]}, steps=10)
    with pytest.raises(ForkError, match="steps"):
        _compare().main([str(tmp_path / "main"), f"{tmp_path / 'other'}=X", "--out", str(tmp_path / "c")])
    fake_sweep(tmp_path / "data2", {"CoP-prefix": [0.9, 0.9]}, sha="other")
    with pytest.raises(ForkError, match="source dataset"):
        _compare().main([str(tmp_path / "main"), f"{tmp_path / 'data2'}=X", "--out", str(tmp_path / "c2")])


def test_a_moved_dataset_is_merged_only_when_asked_and_only_with_the_same_source(tmp_path):
    fake_sweep(tmp_path / "main", {"BC-all": [0.4, 0.5]})
    fake_sweep(tmp_path / "moved", {"CoP-prefix": [0.9, 0.9]}, root="data_v1")
    args = [str(tmp_path / "main"), f"{tmp_path / 'moved'}=X", "--out", str(tmp_path / "c")]
    with pytest.raises(ForkError, match="root"):
        _compare().main(args)
    assert _compare().main(args + ["--moved-data"]) == 0
    fake_sweep(tmp_path / "moved2", {"CoP-prefix": [0.9, 0.9]}, root="data_v1", sha="other")
    with pytest.raises(ForkError, match="source dataset"):
        _compare().main([str(tmp_path / "main"), f"{tmp_path / 'moved2'}=X", "--out", str(tmp_path / "c2"),
                         "--moved-data"])
