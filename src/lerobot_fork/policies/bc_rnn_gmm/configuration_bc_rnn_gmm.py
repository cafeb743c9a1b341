"""Configuration of the BC-RNN-GMM policy (robomimic's `BC_RNN_GMM`, reimplemented as a LeRobot policy).

Defaults are robomimic's BC-RNN-GMM paper settings for low-dim Can (robomimic `config/bc_config.py` plus the
paper overrides: `actor_layer_dims=()`, `rnn.hidden_dim=400`, `gmm.enabled=True`, `train.seq_length=10`).
The trainer's batch size (robomimic: 100) belongs to `lerobot-train`: pass `--batch_size=100`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_fork.errors import ForkError

RNN_TYPES = ("LSTM", "GRU")
STD_ACTIVATIONS = ("softplus", "exp")


@PreTrainedConfig.register_subclass("bc_rnn_gmm")
@dataclass
class BCRNNGMMConfig(PreTrainedConfig):
    """BC-RNN-GMM: an LSTM over low-dim observations with a Gaussian-mixture action head.

    Input: the concatenation of `observation.state` and `observation.environment_state` (then any other
    STATE features, in sorted key order), one vector per frame. Output: `action`. Images are not supported.
    Training sees windows of `seq_length` frames ([B, T, D]); padded frames (`action_is_pad`) carry no loss.
    At rollout the recurrent state is carried across `select_action` calls and reset to zeros every
    `rnn_horizon` steps and on `reset()`.
    """

    # Frames per training window (robomimic train.seq_length). The dataloader yields [B, seq_length, D].
    seq_length: int = 10
    # Rollout: reset the recurrent state to zeros every this many steps (robomimic algo.rnn.horizon).
    rnn_horizon: int = 10
    # Recurrent cell, "LSTM" or "GRU" (robomimic algo.rnn.rnn_type).
    rnn_type: str = "LSTM"
    # Hidden units per recurrent layer (robomimic algo.rnn.hidden_dim; 400 in the low-dim paper configs).
    rnn_hidden_dim: int = 400
    # Stacked recurrent layers (robomimic algo.rnn.num_layers).
    rnn_num_layers: int = 2
    # Hidden sizes of a ReLU MLP between RNN and GMM head; empty = none (robomimic actor_layer_dims=()).
    actor_layer_dims: list[int] = field(default_factory=list)
    # Number of mixture components (robomimic algo.gmm.num_modes).
    num_modes: int = 5
    # Floor added to every component's std after the activation (robomimic algo.gmm.min_std).
    min_std: float = 1e-4
    # Activation that makes stds positive, "softplus" or "exp" (robomimic algo.gmm.std_activation).
    std_activation: str = "softplus"
    # In eval mode, set every std to 1e-4: sample a mode, then (nearly) its mean (robomimic low_noise_eval).
    low_noise_eval: bool = True
    # Component means are squashed by tanh into [-1, 1] (robomimic's default, use_tanh=False). With action
    # normalization other than IDENTITY, targets may leave [-1, 1]: turn this off then.
    tanh_means: bool = True

    # No observation or action normalization by default (robomimic paper config); MEAN_STD / MIN_MAX allowed.
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "STATE": NormalizationMode.IDENTITY,
            "ENV": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    # Adam, lr 1e-4, no weight decay, no gradient clipping (robomimic optim_params.policy; 0 = no clip).
    optimizer_lr: float = 1e-4
    optimizer_weight_decay: float = 0.0
    optimizer_grad_clip_norm: float = 0.0

    # Unused. With `--policy.path=P`, lerobot 0.6.1's lerobot-eval re-applies every --policy.* argument to
    # the loaded config, `--policy.discover_packages_path=lerobot_fork.policies` included: accept it.
    discover_packages_path: str | None = None

    def __post_init__(self):
        super().__post_init__()
        if self.rnn_type not in RNN_TYPES:
            raise ForkError(f"must be one of {RNN_TYPES}, got {self.rnn_type!r}", key="rnn_type")
        if self.std_activation not in STD_ACTIVATIONS:
            raise ForkError(
                f"must be one of {STD_ACTIVATIONS}, got {self.std_activation!r}", key="std_activation"
            )
        for name in ("seq_length", "rnn_horizon", "rnn_hidden_dim", "rnn_num_layers", "num_modes"):
            if getattr(self, name) < 1:
                raise ForkError(f"must be >= 1, got {getattr(self, name)}", key=name)
        if any(d < 1 for d in self.actor_layer_dims):
            raise ForkError(f"sizes must be >= 1, got {self.actor_layer_dims}", key="actor_layer_dims")
        if self.min_std < 0:
            raise ForkError(f"must be >= 0, got {self.min_std}", key="min_std")
        if self.n_obs_steps != 1:
            # History lives in the recurrent state; windows come from seq_length.
            raise ForkError(f"must be 1 for an RNN policy, got {self.n_obs_steps}", key="n_obs_steps")

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(
            lr=self.optimizer_lr,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> None:
        return None

    @property
    def state_keys(self) -> list[str]:
        """Input keys in concatenation order: observation.state, observation.environment_state, others."""
        feats = self.input_features or {}
        lowdim = [k for k, ft in feats.items() if ft.type in (FeatureType.STATE, FeatureType.ENV)]
        head = [k for k in (OBS_STATE, OBS_ENV_STATE) if k in lowdim]
        return head + sorted(k for k in lowdim if k not in head)

    @property
    def input_dim(self) -> int:
        return sum(int(self.input_features[k].shape[-1]) for k in self.state_keys)

    def validate_features(self) -> None:
        if self.image_features:
            raise ForkError(
                f"bc_rnn_gmm takes low-dim inputs only, got {sorted(self.image_features)}",
                key="input_features",
            )
        if not self.state_keys:
            raise ForkError(
                "needs observation.state and/or observation.environment_state", key="input_features"
            )
        if self.action_feature is None:
            raise ForkError("needs an 'action' output feature", key="output_features")

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(range(self.seq_length))

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.seq_length))

    @property
    def reward_delta_indices(self) -> None:
        return None
