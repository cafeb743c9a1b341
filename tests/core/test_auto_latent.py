"""auto's phase projection (`phase_bins`, the `auto_latent` preset for image latents): core/auto.py, step 0."""

import numpy as np
import pytest

from lerobot_fork.core.auto import AutoConfig, detect, phase_labels, phase_projection
from lerobot_fork.core.config import PRESETS, default_preset, get_preset
from lerobot_fork.core.detectors import mine, mine_auto
from lerobot_fork.core.monitor import MonitorConfig
from lerobot_fork.core.synthetic import embedded_task
from lerobot_fork.errors import ForkError

LATENT = get_preset("auto_latent")  # the preset: phase_bins 20, flank 0.6


def _errors(task, config=LATENT):
    batch = mine_auto([p[:4] for p in task], config)
    return batch, batch.tau_f - np.array([p[4] for p in task])


def test_phase_labels_split_each_attempt_evenly():
    np.testing.assert_array_equal(phase_labels(5, 2), [0, 0, 1, 1, 1])
    assert phase_labels(100, 20).tolist() == sorted(phase_labels(100, 20).tolist())
    assert set(phase_labels(100, 20)) == set(range(20)) and phase_labels(1, 20).tolist() == [0]


@pytest.mark.parametrize("seed", range(4))
def test_planted_forks_in_an_embedding_are_never_late(seed):
    # per-episode constants as large as the path and noise 0.2: never late. Not a property of every embedding:
    # with constants up to 3x the path, 4 of 60 random tasks have a fork late by more than 2 (auto on the raw
    # embedding: 12 of the same 60; scripts/dev/auto_latent_planted.py, docs/fork_accuracy.md, auto_latent)
    batch, err = _errors(embedded_task(seed))
    assert err.max() <= 2 and np.median(np.abs(err)) == 0, err
    assert batch.calibration.projection.shape == (128, 19)  # bins - 1 discriminant directions
    assert batch.calibration.as_report()["projection"] == [128, 19]


def test_units_of_one_latent_column_do_not_move_a_fork():
    # the projection standardizes the columns before its Ledoit-Wolf shrinkage, and auto's units follow
    task = embedded_task(5)
    base, _ = _errors(task)
    for col in (0, 77):
        scaled = []
        for os_, as_, of_, af_, fork in task:
            os_, of_ = os_.copy(), of_.copy()
            os_[:, col] *= 1000.0
            of_[:, col] *= 1000.0
            scaled.append((os_, as_, of_, af_, fork))
        moved, _ = _errors(scaled)
        np.testing.assert_array_equal(moved.tau_f, base.tau_f)


def test_identical_successes_give_no_false_fork():
    obs_s, act_s, *_ = embedded_task(3, pairs=2)[0]
    batch = mine_auto([(obs_s, act_s, obs_s.copy(), act_s.copy())] * 3, LATENT, successes=[(obs_s, act_s)] * 4)
    assert batch.fallback.all() and (batch.flat["score"] == 0).all()


def test_the_projection_is_part_of_the_calibration():
    task = embedded_task(1)
    arrays = [p[:4] for p in task]
    a = mine_auto(arrays, LATENT)
    b = mine(arrays, get_preset("auto_latent"), calibration=a.calibration)  # reused: projected again, same forks
    np.testing.assert_array_equal(a.tau_f, b.tau_f)
    for k, (os_, as_, of_, af_) in enumerate(arrays[:3]):
        assert detect(os_, as_, of_, af_, a.calibration, (0, 1, 2), (), LATENT)[0] == a.tau_f[k]
    # learned on the successes alone: the failures do not change it
    succ = [(p[0], p[1]) for p in arrays]
    np.testing.assert_allclose(a.calibration.projection, phase_projection([o for o, _ in succ], 20))
    with pytest.raises(ForkError, match="columns"):
        detect(arrays[0][0][:, :5], arrays[0][1], arrays[0][2][:, :5], arrays[0][3], a.calibration, (0, 1, 2), ())


def test_the_projection_is_fitted_on_at_most_phase_frames_frames():
    task = embedded_task(2)
    succ = [p[0] for p in task]
    total = sum(len(o) for o in succ)
    np.testing.assert_array_equal(phase_projection(succ, 20, max_frames=total), phase_projection(succ, 20))
    small = phase_projection(succ, 20, max_frames=total // 4)  # every 4th frame
    assert small.shape == (128, 19) and not np.allclose(small, phase_projection(succ, 20))
    _, err = _errors(task, LATENT.replace(phase_frames=total // 4))
    assert err.max() <= 2 and np.median(np.abs(err)) == 0, err
    assert LATENT.replace(phase_frames=20_000).hash() == LATENT.hash() != LATENT.replace(phase_frames=500).hash()
    with pytest.raises(ForkError, match="phase_frames"):
        AutoConfig(phase_frames=1)


def test_presets_hashes_and_refusals():
    assert PRESETS["auto_latent"].detector == "auto" and get_preset("auto_latent").phase_bins == 20
    assert get_preset("auto").phase_bins == 0
    assert default_preset("latent") == default_preset("hybrid") == "auto_latent" and default_preset("state") == "auto"
    # the knob added at its default leaves auto's recorded hash as it was; set, it changes it
    assert AutoConfig().hash() == AutoConfig(phase_bins=0).hash() != LATENT.hash()
    assert "phase_bins" in AutoConfig().to_dict()
    for bad in (1, -2, 2.5, True):
        with pytest.raises(ForkError, match="phase_bins"):
            AutoConfig(phase_bins=bad)
    with pytest.raises(ForkError, match="phase_bins"):
        MonitorConfig(detector=LATENT)
    with pytest.raises(ForkError, match="varies"):
        phase_projection([np.ones((10, 3)), np.ones((12, 3))], 4)


def test_curate_config_defaults_to_the_space_preset():
    from lerobot_fork.curation.curate import CurateConfig

    assert CurateConfig().preset == "auto" and CurateConfig(space="latent").preset == "auto_latent"
    assert CurateConfig(space="latent", preset="paper").preset == "paper"
    assert CurateConfig(space="latent", encoder="random_conv").miner().phase_bins == 20
