import math

import numpy as np
import pytest
import torch
from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

from lerobot_fork.errors import ForkError
from lerobot_fork.policies.bc_rnn_gmm import (
    BCRNNGMMConfig,
    BCRNNGMMPolicy,
    GMMParams,
    gmm_log_prob,
    gmm_sample,
    make_bc_rnn_gmm_pre_post_processors,
)
from lerobot_fork.policies.bc_rnn_gmm.modeling_bc_rnn_gmm import LOW_NOISE_STD


def random_batch(b=4, t=10, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        OBS_STATE: torch.randn(b, t, 9, generator=g),
        OBS_ENV_STATE: torch.randn(b, t, 14, generator=g),
        ACTION: torch.rand(b, t, 7, generator=g) * 2 - 1,
    }


def normal_pdf(x, mu, sd):
    return math.exp(-0.5 * ((x - mu) / sd) ** 2) / (sd * math.sqrt(2 * math.pi))


def mixture_log_prob(means, stds, logits, x):
    """log sum_k w_k prod_d N(x_d; mu_kd, sd_kd), written out by hand."""
    w = np.exp(logits - np.max(logits))
    w = w / w.sum()
    total = 0.0
    for k in range(len(w)):
        total += w[k] * np.prod([normal_pdf(x[d], means[k][d], stds[k][d]) for d in range(len(x))])
    return math.log(total)


def test_defaults_are_robomimic_bc_rnn_gmm():
    c = BCRNNGMMConfig(device="cpu")
    assert (c.rnn_type, c.rnn_hidden_dim, c.rnn_num_layers, c.actor_layer_dims) == ("LSTM", 400, 2, [])
    assert (c.seq_length, c.rnn_horizon) == (10, 10)
    assert (c.num_modes, c.min_std, c.std_activation, c.low_noise_eval, c.tanh_means) == (
        5,
        1e-4,
        "softplus",
        True,
        True,
    )
    assert set(c.normalization_mapping.values()) == {NormalizationMode.IDENTITY}
    opt = c.get_optimizer_preset()
    assert (type(opt).__name__, opt.lr, opt.weight_decay, opt.grad_clip_norm) == (
        "AdamConfig",
        1e-4,
        0.0,
        0.0,
    )
    assert c.observation_delta_indices == list(range(10)) == c.action_delta_indices
    assert c.reward_delta_indices is None and c.get_scheduler_preset() is None
    assert c.type == "bc_rnn_gmm" and PreTrainedConfig.get_choice_class("bc_rnn_gmm") is BCRNNGMMConfig


@pytest.mark.parametrize(
    "bad",
    [
        {"rnn_type": "transformer"},
        {"std_activation": "relu"},
        {"num_modes": 0},
        {"min_std": -1.0},
        {"n_obs_steps": 2},
        {"actor_layer_dims": [0]},
    ],
)
def test_bad_config_values_are_rejected(bad):
    with pytest.raises(ForkError):
        BCRNNGMMConfig(device="cpu", **bad)


def test_inputs_are_state_then_environment_state(make_config):
    c = make_config()
    assert c.state_keys == [OBS_STATE, OBS_ENV_STATE] and c.input_dim == 23


def test_forward_backward_shapes(make_config):
    torch.manual_seed(0)
    policy = BCRNNGMMPolicy(make_config(actor_layer_dims=[8]))
    batch = random_batch()
    params, state = policy.model(policy._inputs(batch))
    assert params.means.shape == (4, 10, 5, 7) and params.stds.shape == (4, 10, 5, 7)
    assert params.logits.shape == (4, 10, 5)
    assert state[0].shape == (2, 4, 16)  # LSTM h: [layers, B, H]
    loss, info = policy.forward(batch)
    assert loss.ndim == 0 and torch.isfinite(loss) and info["valid_frames"] == 40
    loss.backward()
    for name, p in policy.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name
    per_sample, _ = policy.forward(batch, reduction="none")
    assert per_sample.shape == (4,) and torch.allclose(per_sample.mean(), loss)


def test_gmm_log_prob_matches_a_hand_computed_mixture():
    means = [[0.0, 0.0], [1.0, -1.0]]
    stds = [[1.0, 1.0], [0.5, 2.0]]
    logits = [0.0, math.log(3.0)]  # weights 1/4, 3/4
    x = [0.5, 0.2]
    params = GMMParams(
        torch.tensor(means, dtype=torch.float64),
        torch.tensor(stds, dtype=torch.float64),
        torch.tensor(logits, dtype=torch.float64),
    )
    got = gmm_log_prob(params, torch.tensor(x, dtype=torch.float64)).item()
    want = math.log(
        0.25 * normal_pdf(0.5, 0, 1) * normal_pdf(0.2, 0, 1)
        + 0.75 * normal_pdf(0.5, 1, 0.5) * normal_pdf(0.2, -1, 2)
    )
    assert got == pytest.approx(want, abs=1e-12)
    assert want == pytest.approx(mixture_log_prob(means, stds, np.array(logits), x), abs=1e-12)


def test_head_squashes_means_and_floors_stds(make_config):
    policy = BCRNNGMMPolicy(make_config(num_modes=2))
    head = policy.model.head
    with torch.no_grad():
        for layer, value in ((head.mean, 3.0), (head.scale, -20.0), (head.logits, 0.5)):
            layer.weight.zero_()
            layer.bias.fill_(value)
    out = head(torch.zeros(1, 16))
    assert torch.allclose(out.means, torch.full((1, 2, 7), math.tanh(3.0)))
    softplus = math.log1p(math.exp(-20.0))
    assert torch.allclose(out.stds, torch.full((1, 2, 7), softplus + 1e-4))
    assert torch.allclose(out.logits, torch.full((1, 2), 0.5))
    assert torch.equal(head(torch.zeros(1, 16), low_noise=True).stds, torch.full((1, 2, 7), LOW_NOISE_STD))


def test_loss_is_the_mean_nll_over_unpadded_frames(make_config):
    torch.manual_seed(1)
    policy = BCRNNGMMPolicy(make_config(num_modes=3))
    batch = random_batch(b=2, t=4)
    batch["action_is_pad"] = torch.tensor([[False, False, True, True], [False, False, False, False]])
    params, _ = policy.model(policy._inputs(batch))
    nll = []
    for b, t in [(0, 0), (0, 1), (1, 0), (1, 1), (1, 2), (1, 3)]:
        nll.append(
            -mixture_log_prob(
                params.means[b, t].tolist(),
                params.stds[b, t].tolist(),
                params.logits[b, t].detach().numpy(),
                batch[ACTION][b, t].tolist(),
            )
        )
    loss, info = policy.forward(batch)
    assert info["valid_frames"] == 6
    assert loss.item() == pytest.approx(np.mean(nll), rel=1e-5)
    per_sample, _ = policy.forward(batch, reduction="none")
    assert per_sample.tolist() == pytest.approx([np.mean(nll[:2]), np.mean(nll[2:])], rel=1e-5)

    changed = {k: v.clone() for k, v in batch.items()}
    changed[ACTION][0, 2:] = 0.9  # padded frames: no effect
    assert policy.forward(changed)[0].item() == pytest.approx(loss.item(), rel=1e-6)
    changed[ACTION][0, 1] = 0.9  # a real frame: changes the loss
    assert policy.forward(changed)[0].item() != pytest.approx(loss.item(), rel=1e-6)


def test_loss_uses_learned_stds_in_eval_mode_too(make_config):
    policy = BCRNNGMMPolicy(make_config())
    batch = random_batch()
    train_loss = policy.train().forward(batch)[0].item()
    assert policy.eval().forward(batch)[0].item() == pytest.approx(train_loss, rel=1e-6)


def test_low_noise_samples_are_mode_means_at_the_mixture_weights():
    means = torch.tensor([[-0.5, 0.5], [0.25, 0.0], [0.9, -0.9]])
    weights = torch.tensor([0.2, 0.5, 0.3])
    params = GMMParams(
        means.expand(4000, 3, 2), torch.full((4000, 3, 2), LOW_NOISE_STD), weights.log().expand(4000, 3)
    )
    samples = gmm_sample(params, generator=torch.Generator().manual_seed(0))  # [4000, 2]
    dist = (samples[:, None, :] - means[None]).abs().amax(-1)  # [4000, 3]
    assert dist.min(-1).values.max() < 1e-3
    freq = torch.bincount(dist.argmin(-1), minlength=3) / 4000
    assert torch.allclose(freq, weights, atol=0.03)


def test_rollout_carries_the_hidden_state_and_resets_it_every_horizon(make_config):
    torch.manual_seed(2)
    policy = BCRNNGMMPolicy(make_config(num_modes=1, rnn_horizon=3))
    obs = random_batch(b=1, t=6, seed=3)
    steps = [{k: obs[k][:, t] for k in (OBS_STATE, OBS_ENV_STATE)} for t in range(6)]
    actions = torch.stack([policy.select_action(s)[0] for s in steps])  # [6, 7]

    params, _ = policy.model(policy._inputs(obs), low_noise=True)
    chunk0 = params.means[0, :3, 0]  # from a zero state over frames 0..2
    chunk1, _ = policy.model(policy._inputs(obs)[:, 3:], low_noise=True)  # zero state again at frame 3
    assert torch.allclose(actions[:3], chunk0, atol=1e-3)
    assert torch.allclose(actions[3:], chunk1.means[0, :, 0], atol=1e-3)
    alone, _ = policy.model(policy._inputs(obs)[:, 4:5], low_noise=True)
    assert not torch.allclose(actions[4], alone.means[0, 0, 0], atol=1e-3)  # frame 4 saw frame 3

    policy.select_action(steps[0])  # mid-chunk, then reset: starts from zeros again
    policy.reset()
    again = policy.select_action(steps[3])[0]
    assert torch.allclose(again, chunk1.means[0, 0, 0], atol=1e-3)


def test_save_load_round_trip(make_config, tmp_path):
    torch.manual_seed(3)
    policy = BCRNNGMMPolicy(make_config(rnn_hidden_dim=12, num_modes=4, rnn_type="GRU"))
    policy.save_pretrained(tmp_path / "p")
    pre, post = make_bc_rnn_gmm_pre_post_processors(policy.config)
    pre.save_pretrained(tmp_path / "p")
    post.save_pretrained(tmp_path / "p")

    cfg = PreTrainedConfig.from_pretrained(tmp_path / "p")
    assert isinstance(cfg, BCRNNGMMConfig) and (cfg.rnn_hidden_dim, cfg.num_modes, cfg.rnn_type) == (
        12,
        4,
        "GRU",
    )
    loaded = BCRNNGMMPolicy.from_pretrained(tmp_path / "p")
    assert loaded.config.input_features == policy.config.input_features
    for (name, a), (_, b) in zip(policy.state_dict().items(), loaded.state_dict().items(), strict=True):
        assert torch.equal(a, b), name
    batch = random_batch()
    assert loaded.forward(batch)[0].item() == pytest.approx(policy.forward(batch)[0].item(), rel=1e-7)


def test_dataloader_windows_are_seq_length_with_padding_masks(make_config, make_dataset):
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = make_dataset(lengths=(15, 12))
    cfg = make_config()
    meta = LeRobotDatasetMetadata("local/ds", root=root)
    ds = LeRobotDataset("local/ds", root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta))
    item = ds[10]  # episode 0, frames 10..14 real, 5 padded
    assert item[OBS_STATE].shape == (10, 9) and item[OBS_ENV_STATE].shape == (10, 14)
    assert item[ACTION].shape == (10, 7)
    assert item["action_is_pad"].tolist() == [False] * 5 + [True] * 5
    batch = {k: v[None] for k, v in item.items() if torch.is_tensor(v)}
    policy = BCRNNGMMPolicy(cfg)
    assert policy.forward(batch)[1]["valid_frames"] == 5


def test_select_action_keeps_its_draws_and_reports_their_log_likelihood_under_the_learned_stds(make_config):
    torch.manual_seed(4)
    policy = BCRNNGMMPolicy(make_config(num_modes=3, rnn_horizon=10))
    obs = random_batch(b=2, t=5, seed=5)
    steps = [{k: obs[k][:, t] for k in (OBS_STATE, OBS_ENV_STATE)} for t in range(5)]
    torch.manual_seed(9)
    actions, log_probs = [], []
    for s in steps:
        actions.append(policy.select_action(s))
        log_probs.append(policy.last_action_log_prob)
    actions, log_probs = torch.stack(actions, 1), torch.stack(log_probs, 1)  # [2, 5, 7], [2, 5]

    # the draws are the low-noise head's (the sampling path before log-likelihoods were recorded)
    torch.manual_seed(9)
    state, expected = None, []
    with torch.no_grad():
        for t in range(5):
            low, state = policy.model(policy._inputs(obs)[:, t:t + 1], state, low_noise=True)
            expected.append(gmm_sample(GMMParams(*(p[:, 0] for p in low))))
    assert torch.equal(actions, torch.stack(expected, 1))
    # and log p(action) is under the learned stds, as the training loss scores an action
    learned, _ = policy.model(policy._inputs(obs))
    assert torch.allclose(log_probs, gmm_log_prob(learned, actions), atol=1e-5)
    assert torch.isfinite(log_probs).all() and log_probs.shape == (2, 5)
    policy.reset()
    assert policy.last_action_log_prob is None
