"""Random network distillation (Burda et al. 2019) as an out-of-distribution score on observations: a baseline
for the runtime monitor (FAIL-Detect's RND score, here on the low-dim observation rather than a policy
embedding; written from the paper's description, not from FAIL-Detect's code).

A fixed random MLP (the target) and a trained MLP (the predictor) map standardized observations to the same
space; the predictor is fit to the target on the successful attempts' frames, so its squared error is small on
frames like theirs and grows away from them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from lerobot_fork.errors import ForkError


@dataclass(frozen=True)
class RNDConfig:
    hidden: int = 128
    out: int = 64
    steps: int = 3000
    batch_size: int = 256
    lr: float = 1e-3
    seed: int = 0


def _mlp(d_in: int, hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(),
                         nn.Linear(hidden, d_out))


class RNDScorer:
    """`RNDScorer.fit(frames)`, then `score(obs [T, D]) -> [T]` (squared prediction error per frame)."""

    def __init__(self, mean: np.ndarray, std: np.ndarray, target: nn.Module, predictor: nn.Module):
        self.mean, self.std, self.target, self.predictor = mean, std, target, predictor

    @classmethod
    def fit(cls, episodes: Sequence[np.ndarray], config: RNDConfig = RNDConfig()) -> RNDScorer:
        """episodes: observation arrays [T_k, D] of successful attempts."""
        if not episodes:
            raise ForkError("RND needs at least one episode to fit on")
        x = np.concatenate([np.asarray(e, np.float64) for e in episodes])
        mean, std = x.mean(0), x.std(0)
        std = np.where(std > 0, std, 1.0)
        gen = torch.Generator().manual_seed(config.seed)
        with torch.random.fork_rng():
            torch.manual_seed(config.seed)
            target, predictor = _mlp(x.shape[1], config.hidden, config.out), _mlp(x.shape[1], config.hidden, config.out)
        for p in target.parameters():
            p.requires_grad_(False)
        xt = torch.as_tensor((x - mean) / std, dtype=torch.float32)
        with torch.no_grad():
            yt = target(xt)
        opt = torch.optim.Adam(predictor.parameters(), lr=config.lr)
        for _ in range(config.steps):
            idx = torch.randint(0, len(xt), (min(config.batch_size, len(xt)),), generator=gen)
            loss = ((predictor(xt[idx]) - yt[idx]) ** 2).sum(1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        return cls(mean, std, target.eval(), predictor.eval())

    @torch.no_grad()
    def score(self, obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor((np.asarray(obs, np.float64) - self.mean) / self.std, dtype=torch.float32)
        return ((self.predictor(x) - self.target(x)) ** 2).sum(1).double().numpy()
