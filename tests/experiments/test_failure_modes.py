import json
from dataclasses import asdict

import numpy as np
import pytest

from lerobot_fork.errors import ForkError
from lerobot_fork.experiments.failure_modes import (
    CAN_POS,
    CAN_TO_EEF,
    COARSE,
    KINDS,
    failure_kind,
    failure_modes_markdown,
    kind_fractions,
    read_records,
    record_run,
)


def _episode(z, xy=None, reach=None):
    """environment_state [T, 14] with the can at heights z, horizontal positions xy, gripper distance reach."""
    t = len(z)
    env = np.zeros((t, 14))
    env[:, CAN_POS] = [0.1, -0.25, 0.0]
    env[:, CAN_POS.start + 2] = z
    if xy is not None:
        env[:, CAN_POS.start:CAN_POS.start + 2] = xy
    env[:, CAN_TO_EEF.start] = 0.2 if reach is None else reach
    return env


def test_each_kind_follows_from_what_the_can_did():
    still = [0.83] * 4
    assert failure_kind(_episode(still), success=True) is None
    assert failure_kind(_episode([0.83, 0.95, 0.77, 0.7]), False) == "left the workspace"
    pushed = [[0.1, -0.25], [0.1, -0.24], [0.1, -0.21], [0.1, -0.2]]  # 5 cm along y, never lifted
    assert failure_kind(_episode(still, xy=pushed), False) == "pushed"
    assert failure_kind(_episode(still, reach=[0.2, 0.1, 0.05, 0.04]), False) == "not reached"
    assert failure_kind(_episode(still, reach=[0.2, 0.1, 0.01, 0.04]), False) == "reached, not lifted"
    assert failure_kind(_episode([0.83, 0.9, 0.95, 0.84]), False) == "dropped"
    assert failure_kind(_episode([0.83, 0.9, 0.95, 0.95], reach=[0.2, 0.01, 0.01, 0.02]), False) == \
        "held at the horizon"
    assert failure_kind(_episode([0.83, 0.9, 0.95, 0.95], reach=[0.2, 0.01, 0.01, 0.2]), False) == \
        "set down off target"
    # a can pushed off the table left the workspace, however little it was lifted
    assert failure_kind(_episode([0.83, 0.83, 0.7, 0.6], xy=pushed), False) == "left the workspace"
    assert set(COARSE) == set(KINDS)


def test_kind_fractions_count_failures_only_and_keep_every_kind():
    import pandas as pd

    eps = pd.DataFrame({"method": ["a"] * 4 + ["b"] * 2, "success": [True, False, False, False, True, True],
                        "kind": [None, "pushed", "pushed", "dropped", None, None]})
    table = kind_fractions(eps, ["method"]).set_index("method")
    assert table.loc["a", "failures"] == 3 and table.loc["a", "pushed"] == pytest.approx(2 / 3)
    assert table.loc["a", "dropped"] == pytest.approx(1 / 3) and table.loc["a", "not reached"] == 0
    assert table.loc["b", "failures"] == 0 and table.loc["b", list(KINDS)].sum() == 0


@pytest.mark.slow
def test_recorded_rollouts_reproduce_the_sweep_record_and_a_different_outcome_stops(tmp_path):
    from lerobot_fork.envs.configs import RobosuiteCanEnvConfig
    from lerobot_fork.experiments.figures import plot_failure_kinds, plot_failure_traces
    from lerobot_fork.rollout import run_rollouts
    from lerobot_fork.testing import save_untrained_policy

    sweep, horizon, seeds = tmp_path / "sweep", 10, [7, 8]
    for k, m in enumerate(("A", "B")):
        run = sweep / "runs" / f"n3_s0_{m}"
        policy = save_untrained_policy(run / "train" / "checkpoints" / "000004" / "pretrained_model", k)
        eps = run_rollouts(policy, seeds, RobosuiteCanEnvConfig(episode_length=horizon))
        (run / "result.json").write_text(json.dumps({
            "method": m, "split_seed": 0, "train_pairs": 3, "rollout_seeds": [7, 8], "success": 0.0,
            "episodes": [asdict(e) for e in eps], "config": {"horizon": horizon}, "code_revision": {}}))
    out, root = tmp_path / "fm", None  # root None: the env's default env_args, as the "sweep" used
    for m in ("A", "B"):
        record_run(sweep, root, f"n3_s0_{m}", out, workers=1, log=lambda *_: None)
    episodes, traces = read_records(out)
    assert len(episodes) == 4 and set(episodes.method) == {"A", "B"}
    assert (~episodes.success).all() and set(episodes.kind) <= set(KINDS)
    assert traces[("n3_s0_A", 7)]["can_pos"].shape == (horizon + 1, 3)
    assert "| 3 | 0 | A | 2 | 0.000 |" in failure_modes_markdown(episodes)
    plot_failure_kinds(episodes, tmp_path / "k.png")
    plot_failure_traces((episodes, traces), tmp_path / "t.png")
    assert (tmp_path / "k.png").stat().st_size > 0 and (tmp_path / "t.png").stat().st_size > 0

    # resumable: a recorded run is not rolled out again
    stamp = (out / "runs" / "n3_s0_A.json").stat().st_mtime_ns
    record_run(sweep, root, "n3_s0_A", out, workers=1, log=lambda *_: None)
    assert (out / "runs" / "n3_s0_A.json").stat().st_mtime_ns == stamp

    # an outcome the sweep did not record (another policy, another simulator) stops, and writes nothing
    rec_path = sweep / "runs" / "n3_s0_B" / "result.json"
    rec = json.loads(rec_path.read_text())
    rec["episodes"][1]["final_digest"] = "0" * 40
    rec_path.write_text(json.dumps(rec))
    with pytest.raises(ForkError, match="seed 8"):
        record_run(sweep, root, "n3_s0_B", tmp_path / "fm2", workers=1, log=lambda *_: None)
    assert not (tmp_path / "fm2" / "runs").exists()
