"""BC-RNN-GMM (robomimic) as a LeRobot policy, type name `bc_rnn_gmm`. Importing this package registers it."""

from .configuration_bc_rnn_gmm import BCRNNGMMConfig
from .modeling_bc_rnn_gmm import BCRNNGMMPolicy, GMMParams, gmm_distribution, gmm_log_prob, gmm_sample
from .processor_bc_rnn_gmm import make_bc_rnn_gmm_pre_post_processors

__all__ = [
    "BCRNNGMMConfig",
    "BCRNNGMMPolicy",
    "GMMParams",
    "gmm_distribution",
    "gmm_log_prob",
    "gmm_sample",
    "make_bc_rnn_gmm_pre_post_processors",
]
