import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_fork.data import CAN_PAIRED_SAMPLE
from lerobot_fork.experiments.monitor_eval import (
    DETECTORS,
    PRIVILEGED,
    STALL,
    UNION,
    MonitorEvalConfig,
    failure_event,
    load_records,
    metrics_frame,
    not_lifted_trace,
    run_eval,
)

REPO = Path(__file__).resolve().parents[2]


def _fake_sweep(root: Path, sweep: Path, methods) -> None:
    """A sweep folder as recipes/lowdim_can/sweep.py leaves it: each run's final checkpoint (here an untrained
    bc_rnn_gmm) and the CoP run's curated metadata with its truncation table."""
    from lerobot_fork.curation.curate import CurateConfig, curate
    from lerobot_fork.testing import save_untrained_policy

    for k, m in enumerate(methods):
        save_untrained_policy(sweep / "runs" / f"n3_s0_{m}" / "train" / "checkpoints" / "000004" / "pretrained_model", k)
    curate("local/can_sample", root, "local/n3_s0_CoP-prefix", sweep / "runs" / "n3_s0_CoP-prefix" / "data",
           CurateConfig(rule="cop_prefix", train_pairs=(0, 1, 2), seed=0), report=False, progress=False)


def _sample_sweep(tmp_path: Path) -> tuple[Path, Path]:
    """The bundled sample converted, and a fake sweep of two untrained policies over it -> (root, sweep)."""
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    root = tmp_path / "sample"
    convert_robomimic(CAN_PAIRED_SAMPLE, "local/can_sample", root)
    sweep = tmp_path / "sweep"
    _fake_sweep(root, sweep, ("BC-all", "CoP-prefix"))
    return root, sweep


@pytest.mark.slow
def test_the_protocol_records_every_detector_on_the_same_rollouts_and_reports_from_the_records(tmp_path):
    root, sweep = _sample_sweep(tmp_path)
    cfg = MonitorEvalConfig(sweep=str(sweep), repo_id="local/can_sample", root=str(root), out=str(tmp_path / "ev"),
                            train_pairs=3, methods=("BC-all", "CoP-prefix"), test_seeds=(10, 3),
                            calibration_seeds=(20, 2), alpha=0.2, horizon=12, workers=1)
    out = run_eval(cfg, log=lambda *_: None)
    episodes, traces, record = load_records(out)
    assert len(episodes) == 2 * 5 and set(episodes.set) == {"calibration", "test"}
    for e in episodes.episode:
        lengths = {len(traces[f"{e}/{d}"]) for d in (*DETECTORS, STALL)}
        assert lengths == {12}  # untrained policies never succeed: every episode runs to the horizon
    np.testing.assert_array_equal(traces[f"{episodes.episode[0]}/length"], np.arange(1, 13))
    # both policies started from the same initial states
    a = np.load(out / "rollouts" / "n3_s0_BC-all.npz")
    b = np.load(out / "rollouts" / "n3_s0_CoP-prefix.npz")
    np.testing.assert_array_equal(a["10/obs/environment_state"][0], b["10/obs/environment_state"][0])
    assert not np.array_equal(a["10/action"], b["10/action"])

    metrics = metrics_frame(episodes, traces, record)
    assert set(metrics.detector) == {*DETECTORS, STALL, UNION, PRIVILEGED}
    demos = metrics[metrics.calibration == "demos"]
    assert sorted(demos.detector) == ["fork-monitor", UNION]
    lib = record["libraries"]["0"]
    assert np.isfinite(lib["threshold"]) and np.isfinite(lib["union"]["stall_threshold"])
    assert lib["threshold"] <= lib["union"]["threshold"]  # S alone at alpha, in the union at alpha / 2
    assert set(record["policies"]) == {"n3_s0_BC-all", "n3_s0_CoP-prefix"}
    roll = metrics[metrics.calibration == "rollouts"]
    assert (roll.tpr == 0).all()  # no successful calibration rollout: no finite threshold, never an alarm

    # resume: the recorded rollouts are reused, the records rebuilt identically
    stamp = (out / "rollouts" / "n3_s0_BC-all.npz").stat().st_mtime_ns
    run_eval(cfg, log=lambda *_: None)
    assert (out / "rollouts" / "n3_s0_BC-all.npz").stat().st_mtime_ns == stamp
    again = load_records(out)[1]
    assert all(np.array_equal(again[k], traces[k]) for k in traces)

    report = [sys.executable, str(REPO / "recipes" / "monitor_eval" / "report.py"), str(out)]
    assert subprocess.run(report, capture_output=True, text=True).returncode == 0
    for name in ("roc.png", "traces.png", "can_height.png"):
        assert (out / name).stat().st_size > 0
    assert subprocess.run([*report, "--check"], capture_output=True).returncode == 0
    (out / "results.md").write_text((out / "results.md").read_text().replace("0.", "9.", 1))
    assert subprocess.run([*report, "--check"], capture_output=True).returncode == 1
    with pytest.raises(Exception, match="another config"):
        run_eval(MonitorEvalConfig(**{**cfg.__dict__, "alpha": 0.3}), log=lambda *_: None)


@pytest.mark.slow
def test_perturbed_starts_move_only_the_set_they_are_asked_for(tmp_path):
    from lerobot_fork.experiments.monitor_eval import record_rollouts

    root, sweep = _sample_sweep(tmp_path)
    base = {"sweep": str(sweep), "repo_id": "local/can_sample", "root": str(root), "train_pairs": 3,
            "methods": ("BC-all",), "test_seeds": (10, 1), "calibration_seeds": (20, 1), "horizon": 3, "workers": 1}
    nominal = np.load(record_rollouts(MonitorEvalConfig(**base, out=str(tmp_path / "a")), 0, "BC-all", log=print))
    perturbed = np.load(record_rollouts(MonitorEvalConfig(**base, out=str(tmp_path / "b"), test_perturbation=0.05), 0,
                                        "BC-all", log=print))
    np.testing.assert_array_equal(nominal["20/obs/agent_pos"], perturbed["20/obs/agent_pos"])  # calibration
    assert np.linalg.norm(nominal["10/obs/agent_pos"][0, :3] - perturbed["10/obs/agent_pos"][0, :3]) > 0.02  # test
    np.testing.assert_array_equal(nominal["10/obs/environment_state"][0, 7:],
                                  perturbed["10/obs/environment_state"][0, 7:])  # the same can placement
    both = np.load(record_rollouts(MonitorEvalConfig(**base, out=str(tmp_path / "c"), test_perturbation=0.05,
                                                     calibration_perturbation=0.05), 0, "BC-all", log=print))
    np.testing.assert_array_equal(both["10/obs/agent_pos"], perturbed["10/obs/agent_pos"])  # test: as before
    assert np.linalg.norm(nominal["20/obs/agent_pos"][0, :3] - both["20/obs/agent_pos"][0, :3]) > 0.02  # calibration


@pytest.mark.slow
def test_a_grown_calibration_set_rolls_out_only_the_new_seeds(tmp_path):
    from lerobot_fork.experiments.monitor_eval import record_rollouts

    root, sweep = _sample_sweep(tmp_path)
    base = {"sweep": str(sweep), "repo_id": "local/can_sample", "root": str(root), "train_pairs": 3,
            "methods": ("BC-all",), "test_seeds": (10, 1), "horizon": 3, "workers": 1, "out": str(tmp_path / "a")}
    small = MonitorEvalConfig(**base, calibration_seeds=(20, 1))
    path = record_rollouts(small, 0, "BC-all", log=print)
    first = dict(np.load(path))
    logs = []
    record_rollouts(MonitorEvalConfig(**base, calibration_seeds=(20, 2)), 0, "BC-all", log=logs.append)
    grown = dict(np.load(path))
    assert logs == [logs[0]] and "1 rollouts added to 2" in logs[0]  # seed 21 only
    assert all(np.array_equal(grown[k], v) for k, v in first.items())  # the recorded episodes kept as they were
    fresh = dict(np.load(record_rollouts(MonitorEvalConfig(**{**base, "out": str(tmp_path / "b")},
                                                           calibration_seeds=(20, 2)), 0, "BC-all", log=print)))
    assert grown.keys() == fresh.keys() and all(np.array_equal(grown[k], fresh[k]) for k in fresh)
    stamp = path.stat().st_mtime_ns
    record_rollouts(MonitorEvalConfig(**base, calibration_seeds=(20, 2)), 0, "BC-all", log=logs.append)
    assert path.stat().st_mtime_ns == stamp and len(logs) == 1  # complete: untouched


def test_the_privileged_reference_counts_steps_until_the_can_is_first_lifted():
    from lerobot_fork.experiments.failure_modes import LIFT

    z = 0.8 + np.array([0.0, 0.0, 0.01, LIFT + 0.001, 0.0, 0.0])  # before step 0 .. after step 4
    np.testing.assert_array_equal(not_lifted_trace(z), [1, 2, 3, 0, 0])  # lifted as seen before step 3
    np.testing.assert_array_equal(not_lifted_trace(np.full(5, 0.8)), [1, 2, 3, 4])  # never lifted: length


def test_failure_event_is_the_first_step_with_the_can_below_the_bins():
    from lerobot_fork.sim.expert import CAN_GONE_Z

    env = np.zeros((6, 14))
    env[:, 9] = [0.9, 0.9, 0.85, CAN_GONE_Z - 0.01, 0.5, 0.5]  # observations before step 0 .. after step 4
    assert failure_event({"obs": {"environment_state": env}}) == 2  # after step 2
    env[:, 9] = 0.9
    assert failure_event({"obs": {"environment_state": env}}) is None
    assert json.dumps(MonitorEvalConfig(sweep="s", repo_id="r", root="x", out="o").__dict__, default=str)


def test_failure_kinds_follow_the_can_height():
    from lerobot_fork.experiments.monitor_eval import failure_kind

    def ep(z, success=False):
        env = np.zeros((len(z), 14))
        env[:, 9] = z
        return {"obs": {"environment_state": env}, "success": np.array(success)}

    assert failure_kind(ep([0.83, 0.83, 0.84])) == "never lifted"
    assert failure_kind(ep([0.83, 0.95, 0.70])) == "left the workspace"
    assert failure_kind(ep([0.83, 0.95, 0.83])) == "dropped"
    assert failure_kind(ep([0.83, 0.95, 0.95])) == "held at the horizon"
    assert failure_kind(ep([0.83, 0.95, 0.86], success=True)) is None


def test_every_committed_monitor_results_folder_matches_its_records():
    folders = sorted((REPO / "recipes" / "monitor_eval" / "results").glob("*/"))
    assert folders
    for folder in folders:
        if (folder / "perturbation_probe.csv").is_file():  # perturbation_probe.py's folders: their own table
            cmd = ["perturbation_probe.py", "--out", str(folder), "--check"]
        else:
            cmd = ["report.py", str(folder), "--check"]
        done = subprocess.run([sys.executable, str(REPO / "recipes" / "monitor_eval" / cmd[0]), *cmd[1:]],
                              capture_output=True, text=True)
        assert done.returncode == 0, (folder, done.stdout, done.stderr)


def test_alarm_tables_count_the_test_rollouts_each_detector_alarms():
    import pandas as pd

    from lerobot_fork.experiments.monitor_eval import alarmed_by_kind, alarmed_by_policy

    rows, traces = [], {}
    spec = [("calibration", True, None, 1.0)] * 4 + [("test", False, "never lifted", 5.0),
                                                      ("test", False, "never lifted", 0.5),
                                                      ("test", False, "dropped", 5.0), ("test", True, None, 5.0)]
    for k, (which, ok, kind, peak) in enumerate(spec):
        e = f"p/{k}"
        rows.append({"episode": e, "method": "p", "split_seed": 0, "seed": k, "set": which, "success": ok,
                     "steps": 20, "event_step": None, "failure_kind": kind})
        for det in DETECTORS:
            traces[f"{e}/{det}"] = np.linspace(0.0, peak, 20)
        traces[f"{e}/can_z"] = np.zeros(21)
    record = {"config": {"alpha": 0.25}, "libraries": {"0": {"threshold": 1.0, "threshold_info": {}}}}
    table = alarmed_by_kind(pd.DataFrame(rows), traces, record).set_index("detector")
    assert table.loc["fork-monitor", "never lifted"] == "1 / 2" and table.loc["rnd", "dropped"] == "1 / 1"
    assert "left the workspace" not in table.columns  # no failure of that kind
    per_policy = alarmed_by_policy(pd.DataFrame(rows), traces, record).set_index("detector")
    assert per_policy.loc["fork-monitor", "p"] == "2/3, 1/1"


def test_the_union_alarms_when_either_term_passes_its_threshold_at_half_alpha():
    import pandas as pd

    from lerobot_fork.core.monitor import conformal_threshold
    from lerobot_fork.experiments.monitor_eval import scored_traces, thresholds, union_thresholds

    rows, traces = [], {}
    cal_s, cal_d = np.arange(20.0), np.arange(20.0)[::-1] / 10  # calibration maxima of S and of d
    spec = [("calibration", True, s, d) for s, d in zip(cal_s, cal_d, strict=True)]
    spec += [("test", False, 30.0, 0.5), ("test", False, 1.0, 5.0), ("test", True, 1.0, 0.5)]
    for k, (which, ok, s, d) in enumerate(spec):
        e = f"p/{k}"
        rows.append({"episode": e, "method": "p", "split_seed": 0, "seed": k, "set": which, "success": ok,
                     "steps": 10, "event_step": None, "failure_kind": None if ok else "never lifted"})
        for det in DETECTORS:
            traces[f"{e}/{det}"] = np.linspace(0.0, s, 10)
        traces[f"{e}/{STALL}"] = np.linspace(0.0, d, 10)
        traces[f"{e}/can_z"] = np.zeros(11)
    episodes = pd.DataFrame(rows)
    record = {"config": {"alpha": 0.2}, "libraries": {"0": {"threshold": 1.0, "threshold_info": {},
                                                            "union": {"threshold": 100.0, "stall_threshold": 2.0}}}}
    tau_s, tau_d = union_thresholds(episodes, traces, 0.2)[0]
    assert (tau_s, tau_d) == (conformal_threshold(cal_s, 0.1), conformal_threshold(cal_d, 0.1)) == (18.0, 1.8)
    _, scored = scored_traces(episodes, traces, record)
    alarmed = [scored[f"p/{k}/{UNION}"].max() > 1.0 for k in (20, 21, 22)]
    assert alarmed == [True, True, False]  # S alone, d alone, neither
    demos = [scored[f"p/{k}/{UNION}@demos"].max() > 1.0 for k in (20, 21, 22)]
    assert demos == [False, True, False]  # under the library's thresholds S = 30 stays below 100
    thr = thresholds(episodes, traces, record).set_index(["detector", "calibration"])
    assert thr.loc[(UNION, "rollouts"), "threshold"] == 1.0 and "18.000" in thr.loc[(UNION, "rollouts"), "note"]
