"""Reinforcement-learning baselines with Stable-Baselines3 (rl-baselines3-zoo style).

- :mod:`~haru_sim.training.hyperparams`: ``agents/rl/<algo>.yml`` and ``--set`` overrides;
- :mod:`~haru_sim.training.envs`: the Monitor-ed, replayable training envs and the vec env;
- :mod:`~haru_sim.training.checkpoints`: checkpoints after the update and exact resume;
- :mod:`~haru_sim.training.train`: :func:`train_rl`, :func:`train_seeds`, agent presets;
- :mod:`~haru_sim.training.monitor`: reading Monitor files back;
- :mod:`~haru_sim.training.plots`, :mod:`~haru_sim.training.tables`: the training curve and
  the table over training seeds;
- :mod:`~haru_sim.training.priors`: the intervention prior of a fresh learner;
- :mod:`~haru_sim.training.search`: the grid search on the validation split;
- :mod:`~haru_sim.training.curves`: learning curves per algorithm over seeds, with the
  scripted agents' levels.

The reward the learners are trained on is :mod:`haru_sim.env.reward` (weights in
``agents/rl/<algo>.yml``'s ``env_kwargs``).

The trained model acts as an agent through :class:`haru_sim.policies.learned.LearnedPolicy`.
"""

from haru_sim.training.checkpoints import (
    CHECKPOINT_PREFIX,
    latest_checkpoint,
    list_checkpoints,
    resumable_checkpoint,
    save_checkpoint,
)
from haru_sim.training.envs import (
    MONITOR_KEYS,
    SCORE_KEYS,
    EpisodeScoresInfo,
    ReplayableEpisodes,
    episode_seed,
    make_env_fn,
    make_vec_env,
)
from haru_sim.training.hyperparams import HYPERPARAMS_DIR, apply_overrides, load_hyperparams
from haru_sim.training.monitor import read_monitor, read_monitor_csv
from haru_sim.training.plots import plot_training_curve, rolling_mean
from haru_sim.training.search import SearchResult, grid_search
from haru_sim.training.tables import seed_summary
from haru_sim.training.train import TrainResult, train_rl, train_seeds, write_agent_preset

__all__ = [
    "CHECKPOINT_PREFIX", "HYPERPARAMS_DIR", "MONITOR_KEYS", "SCORE_KEYS", "EpisodeScoresInfo",
    "ReplayableEpisodes", "SearchResult", "TrainResult", "apply_overrides", "episode_seed", "latest_checkpoint",
    "list_checkpoints", "load_hyperparams", "make_env_fn", "make_vec_env", "plot_training_curve",
    "grid_search", "read_monitor", "read_monitor_csv", "resumable_checkpoint", "rolling_mean", "save_checkpoint",
    "seed_summary", "train_rl", "train_seeds", "write_agent_preset",
]
