"""Pre/post-processing pipelines of the BC-RNN-GMM policy: LeRobot's default rename -> batch -> device ->
normalize and unnormalize -> cpu. With the default IDENTITY normalization both are pass-throughs."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from .configuration_bc_rnn_gmm import BCRNNGMMConfig


def make_bc_rnn_gmm_pre_post_processors(
    config: BCRNNGMMConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """The (preprocessor, postprocessor) pair that `lerobot-train` / `lerobot-eval` use for bc_rnn_gmm."""
    return make_default_pre_post_processors(config, dataset_stats)
