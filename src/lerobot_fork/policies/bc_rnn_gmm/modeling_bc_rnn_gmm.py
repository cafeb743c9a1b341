"""BC-RNN-GMM policy: an LSTM (or GRU) over low-dim observations, a Gaussian-mixture action head.

Reimplements robomimic's `RNNGMMActorNetwork` / `BC_RNN_GMM` on LeRobot's `PreTrainedPolicy` API:
- network: concat(low-dim obs) -> RNN (2 x 400) -> optional ReLU MLP -> linear heads for the K component
  means (tanh-squashed), the K component scales (softplus + min_std) and the K mixture logits;
- loss: negative log-likelihood of the action under MixtureSameFamily(Categorical, Independent(Normal)),
  averaged over the non-padded frames of each [B, T] window;
- rollout: one step per `select_action` call; the recurrent state is carried over and reset to zeros every
  `rnn_horizon` calls and on `reset()`; with `low_noise_eval` the stds are 1e-4 in eval mode, so an action
  is (nearly) the mean of a sampled mode. Sampling uses torch's global RNG: seed it for reproducible rollouts.

One deliberate difference: `forward` (the training / validation loss) always uses the learned stds, also
in eval mode; robomimic's validation loss uses the low-noise stds there.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from torch import Tensor, nn
from torch import distributions as D

from .configuration_bc_rnn_gmm import BCRNNGMMConfig

LOW_NOISE_STD = 1e-4  # robomimic's eval-time std when low_noise_eval is on


class GMMParams(NamedTuple):
    """Parameters of a batch of Gaussian mixtures over actions."""

    means: Tensor  # [..., K, A]
    stds: Tensor  # [..., K, A]
    logits: Tensor  # [..., K]


def gmm_distribution(params: GMMParams) -> D.MixtureSameFamily:
    """The mixture as a torch distribution: batch shape [...], event shape [A]."""
    components = D.Independent(D.Normal(loc=params.means, scale=params.stds), 1)
    return D.MixtureSameFamily(D.Categorical(logits=params.logits), components)


def gmm_log_prob(params: GMMParams, actions: Tensor) -> Tensor:
    """log p(actions) under the mixture: [..., A] -> [...]."""
    return gmm_distribution(params).log_prob(actions)


def gmm_sample(params: GMMParams, generator: torch.Generator | None = None) -> Tensor:
    """Draw one action per mixture: pick a mode from the logits, then sample its Gaussian. [..., A]."""
    means, stds, logits = params
    batch_shape, (k, a) = logits.shape[:-1], means.shape[-2:]
    probs = torch.softmax(logits, dim=-1).reshape(-1, k)  # [N, K]
    mode = torch.multinomial(probs, 1, generator=generator)  # [N, 1]
    index = mode[:, :, None].expand(-1, 1, a)  # [N, 1, A]
    mu = means.reshape(-1, k, a).gather(1, index)[:, 0]  # [N, A]
    sd = stds.reshape(-1, k, a).gather(1, index)[:, 0]  # [N, A]
    noise = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
    return (mu + sd * noise).reshape(*batch_shape, a)


class GMMHead(nn.Module):
    """Linear heads from features to GMM parameters (robomimic: one linear decoder per output)."""

    def __init__(self, in_dim: int, action_dim: int, config: BCRNNGMMConfig):
        super().__init__()
        self.num_modes, self.action_dim = config.num_modes, action_dim
        self.min_std, self.tanh_means = config.min_std, config.tanh_means
        self.std_activation = F.softplus if config.std_activation == "softplus" else torch.exp
        self.mean = nn.Linear(in_dim, config.num_modes * action_dim)
        self.scale = nn.Linear(in_dim, config.num_modes * action_dim)
        self.logits = nn.Linear(in_dim, config.num_modes)

    def forward(self, h: Tensor, low_noise: bool = False) -> GMMParams:
        """h: [..., H] -> GMMParams with means/stds [..., K, A], logits [..., K]."""
        means = self.mean(h).unflatten(-1, (self.num_modes, self.action_dim))
        if self.tanh_means:
            means = torch.tanh(means)
        if low_noise:
            stds = torch.full_like(means, LOW_NOISE_STD)
        else:
            scale = self.scale(h).unflatten(-1, (self.num_modes, self.action_dim))
            stds = self.std_activation(scale) + self.min_std
        return GMMParams(means, stds, self.logits(h))


class BCRNNGMM(nn.Module):
    """The network: RNN over [B, T, D] inputs, then the GMM head per frame."""

    def __init__(self, input_dim: int, action_dim: int, config: BCRNNGMMConfig):
        super().__init__()
        rnn_cls = nn.LSTM if config.rnn_type == "LSTM" else nn.GRU
        self.rnn = rnn_cls(
            input_size=input_dim,
            hidden_size=config.rnn_hidden_dim,
            num_layers=config.rnn_num_layers,
            batch_first=True,
        )
        layers: list[nn.Module] = []
        width = config.rnn_hidden_dim
        for dim in config.actor_layer_dims:
            layers += [nn.Linear(width, dim), nn.ReLU()]
            width = dim
        self.mlp = nn.Sequential(*layers)
        self.head = GMMHead(width, action_dim, config)

    def forward(self, x: Tensor, state=None, low_noise: bool = False) -> tuple[GMMParams, object]:
        """x: [B, T, D]; state: RNN state or None (zeros). Returns GMM params over [B, T], new state."""
        out, state = self.rnn(x, state)  # out: [B, T, H]
        return self.head(self.mlp(out), low_noise=low_noise), state


class BCRNNGMMPolicy(PreTrainedPolicy):
    """LeRobot policy wrapper around `BCRNNGMM` (see the module docstring)."""

    config_class = BCRNNGMMConfig
    name = "bc_rnn_gmm"

    def __init__(self, config: BCRNNGMMConfig, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.model = BCRNNGMM(config.input_dim, int(config.action_feature.shape[-1]), config)
        self.reset()

    def get_optim_params(self):
        return self.parameters()

    def reset(self):
        """Call at every env reset: clears the recurrent state and the step counter."""
        self._rnn_state = None
        self._rnn_step = 0
        self.last_action_log_prob = None

    def _inputs(self, batch: dict[str, Tensor]) -> Tensor:
        """Concatenate the low-dim inputs along the feature axis: [B, (T,) D]."""
        return torch.cat([batch[key] for key in self.config.state_keys], dim=-1)

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Mean negative log-likelihood of the actions over the non-padded frames.

        batch: each input key [B, T, D_k] (or [B, D_k], read as T = 1), `action` [B, T, A] and optional
        `<key>_is_pad` [B, T]. reduction "mean" -> scalar; "none" -> per-sample loss [B].
        """
        x = self._inputs(batch)
        actions = batch[ACTION]
        if x.ndim == 2:
            x, actions = x[:, None], actions[:, None]
        pad = torch.zeros(actions.shape[:2], dtype=torch.bool, device=actions.device)  # [B, T]
        for key in (ACTION, *self.config.state_keys):
            is_pad = batch.get(f"{key}_is_pad")
            if is_pad is not None:
                pad = pad | is_pad.reshape(pad.shape).bool()
        valid = (~pad).to(actions.dtype)  # [B, T]

        params, _ = self.model(x)
        log_prob = gmm_log_prob(params, actions)  # [B, T]
        nll = -(log_prob * valid)
        per_sample = nll.sum(1) / valid.sum(1).clamp(min=1.0)  # [B]
        mean_loss = nll.sum() / valid.sum().clamp(min=1.0)
        info = {"log_likelihood": -mean_loss.item(), "valid_frames": int(valid.sum().item())}
        if reduction == "none":
            return per_sample, info
        if reduction != "mean":
            raise ValueError(f"reduction must be 'mean' or 'none', got {reduction!r}")
        return mean_loss, info

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """One rollout step (stateful, like `select_action`): [B, 1, A]."""
        return self.select_action(batch)[:, None]

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """One action per env for the current observations [B, D_k]; advances the recurrent state. [B, A]."""
        self.eval()
        if self._rnn_step % self.config.rnn_horizon == 0:
            self._rnn_state = None  # zeros, as robomimic's get_rnn_init_state
        x = self._inputs(batch)[:, None]  # [B, 1, D]
        params, self._rnn_state = self.model(x, self._rnn_state)  # the learned stds
        self._rnn_step += 1
        learned = GMMParams(*(p[:, 0] for p in params))
        drawn = learned._replace(stds=torch.full_like(learned.stds, LOW_NOISE_STD)) if self.config.low_noise_eval \
            else learned  # what GMMHead(low_noise=True) gives: the same means and logits
        action = gmm_sample(drawn)
        # log p(action) under the learned mixture: the policy's own failure score (FAIL-Detect's logpZO analogue)
        self.last_action_log_prob = gmm_log_prob(learned, action)  # [B]
        return action
