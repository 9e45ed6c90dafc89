"""Behaviour cloning: a learner's warm start from a scripted agent's decisions.

A fresh learner meets the rare intervention opportunities (under one a minute) too seldom to
learn to take them: PPO from scratch learns the gaze and stops intervening. Cloning a scripted
mediator first gives it a policy that already intervenes where the mediator would; PPO then
fine-tunes that policy on the env's reward (the closed-loop judge's prices).

The zoo key ``imitation`` (a mapping of :class:`ImitationConfig` fields) turns it on for a
fresh PPO / A2C learner in :func:`haru_sim.training.train.train_rl`::

    imitation: {teacher: mmvap_tuned, episodes: 48, epochs: 40, intervention_weight: 3.0}

1. **Demonstrations.** The teacher (an agent preset) drives the learner's own training env
   (the same wrappers: action repeat, frame stack; episodes seeded from (seed, rank, episode)):
   at every decision it sees the newest frame and the step's info, as an agent in the
   evaluation would at that step, and its action is held for the decision's control steps. The
   learner's stacked observation and the teacher's action are kept, with the discounted return
   from that decision (the critic's target) and each episode's scores (the teacher's level at
   the learner's decision rate). Stored in ``OUT/imitation/demonstrations.npz`` with what
   they depend on (the teacher's parameters, env settings, seed, ...), so a rerun of the same
   collection reads them back instead of collecting again.
2. **Cloning.** The policy's two heads are fitted by cross-entropy to the teacher's gaze and
   intervention choices (an intervention request, rare, weighs ``intervention_weight`` times a
   "none"), and the critic by squared error to the returns, on mini-batches for ``epochs``
   passes. The cloned model is saved as ``OUT/imitation/bc_model.zip`` (an ordinary model:
   ``rl eval`` scores it), then PPO starts from it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import ACTION_NVEC, NO_INTERVENTION
from haru_sim.mediation.scoring import METRIC_NAMES

DEMONSTRATIONS = "demonstrations.npz"
BC_MODEL = "bc_model.zip"


@dataclass
class ImitationConfig:
    """The ``imitation`` zoo key: who is cloned, on how many episodes, how long."""

    teacher: str = "mmvap_tuned"      # an agent preset (name, or a YAML path; a relative one
                                      # may be relative to the repository)
    episodes: int = 48                # teacher episodes on the training split
    epochs: int = 40                  # passes over the demonstrations
    batch_size: int = 256
    learning_rate: float = 1.0e-3
    intervention_weight: float = 1.0  # weight of an intervention request in the loss ("none": 1)
    value_coef: float = 0.5           # weight of the critic's squared error

    def __post_init__(self) -> None:
        for name in ("episodes", "epochs", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"imitation.{name} must be >= 1, got {getattr(self, name)}",
                                  field=f"imitation.{name}")
        for name in ("learning_rate", "intervention_weight"):
            if not float(getattr(self, name)) > 0:
                raise ConfigError(f"imitation.{name} must be > 0, got {getattr(self, name)}",
                                  field=f"imitation.{name}")
        if float(self.value_coef) < 0:
            raise ConfigError(f"imitation.value_coef must be >= 0, got {self.value_coef}",
                              field="imitation.value_coef")


def imitation_config(value: Any) -> ImitationConfig:
    """The :class:`ImitationConfig` of a zoo entry's ``imitation`` mapping, every value
    type-checked (unknown keys are a ConfigError listing the valid ones)."""
    from haru_sim.configs import from_mapping

    if isinstance(value, ImitationConfig):
        return value
    return from_mapping(ImitationConfig, value, source="imitation", what="imitation key")


@dataclass
class Demonstrations:
    """The teacher's decisions in the learner's env: ``obs`` (n, *obs_shape), ``actions``
    (n, 2), ``returns`` (n,), and one dict of scores per episode."""

    obs: np.ndarray
    actions: np.ndarray
    returns: np.ndarray
    episode_scores: list[dict[str, float]]

    #: What they were collected with (teacher parameters, env settings, seed, ...): a file is
    #: reused only for the same collection.
    key: dict[str, Any] = field(default_factory=dict)

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, obs=self.obs, actions=self.actions, returns=self.returns,
                            scores=json.dumps(self.episode_scores),
                            key=json.dumps(self.key, sort_keys=True, default=str))

    @classmethod
    def load(cls, path: Path) -> Demonstrations:
        try:
            d = np.load(path)
            return cls(d["obs"], d["actions"], d["returns"], json.loads(str(d["scores"])),
                       json.loads(str(d["key"])) if "key" in d else {})
        except (OSError, ValueError, KeyError) as exc:
            raise ConfigError(f"{path}: not a demonstrations file ({exc})", source=path) from exc

    def summary(self) -> dict[str, float]:
        """Per-episode means of the teacher's scores and of its intervention requests."""
        n = max(len(self.episode_scores), 1)
        out = {"episodes": float(len(self.episode_scores)), "decisions": float(len(self.obs)),
               "requests_per_episode": float(np.sum(self.actions[:, 1] != NO_INTERVENTION)) / n}
        for name in ("gaze_correctness", "interventions", "inappropriate", "mediation_recall"):
            vals = [s.get(name) for s in self.episode_scores]
            vals = [float(v) for v in vals if v is not None and np.isfinite(v)]
            if vals:
                out[name] = float(np.mean(vals))
        return out


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """The return from each step of one episode, ``sum_k gamma^k r[t+k]``."""
    out = np.zeros(len(rewards), dtype=np.float64)
    acc = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        acc = float(rewards[t]) + gamma * acc
        out[t] = acc
    return out


def load_teacher(teacher: str):
    """The teacher's agent preset: a name, or a YAML path (as given, else in the repository)."""
    from haru_sim.paths import REPO_ROOT
    from haru_sim.policies import load_agent

    path = Path(teacher)
    if path.suffix in (".yaml", ".yml") and not path.is_absolute() and not path.is_file() \
            and (REPO_ROOT / path).is_file():
        path = REPO_ROOT / path
        return load_agent(path)
    return load_agent(teacher)


def collection_key(teacher: str, env_kwargs: Mapping[str, Any], episodes: int, seed: int,
                   gamma: float, frame_stack: int, action_repeat: int) -> dict[str, Any]:
    """What a collection depends on: the teacher's policy and parameters (not its file name),
    the env settings, seed, episode count, discount and the learner's wrappers."""
    preset = load_teacher(teacher)
    key = {"policy": preset.policy, "params": preset.params, "env_kwargs": dict(env_kwargs),
           "episodes": int(episodes), "seed": int(seed), "gamma": float(gamma),
           "frame_stack": int(frame_stack), "action_repeat": int(action_repeat)}
    return json.loads(json.dumps(key, sort_keys=True, default=str))


def collect_demonstrations(teacher: str, env_kwargs: Mapping[str, Any], episodes: int,
                           seed: int, gamma: float, frame_stack: int = 1,
                           action_repeat: int = 1) -> Demonstrations:
    """``episodes`` episodes of ``teacher`` driving the learner's training env (rank 0 of a
    run seeded ``seed``; see the module doc)."""
    from haru_sim.training.envs import make_env_fn

    preset = load_teacher(teacher)
    clash = {k: v for k, v in preset.env.items() if env_kwargs.get(k) != v}
    if clash:  # the teacher would need another env than the one the learner trains in
        raise ConfigError(f"imitation.teacher {teacher!r} needs env settings {clash} that the "
                          f"training env does not have; set them in env_kwargs",
                          field="imitation.teacher")
    policy = preset.build()
    env = make_env_fn(env_kwargs, 0, seed, None, frame_stack, action_repeat)()
    obs_list, act_list, ret_list, scores = [], [], [], []
    try:
        for episode in range(episodes):
            obs, info = env.reset()
            policy.reset(seed=seed * 100_003 + episode)
            rewards: list[float] = []
            done = False
            while not done:
                newest = obs[-1] if frame_stack > 1 else obs
                a = np.asarray(policy.act(newest, info), dtype=np.int64).reshape(2)
                obs_list.append(np.asarray(obs, dtype=np.float32))
                act_list.append(a)
                obs, reward, terminated, truncated, info = env.step(a)
                rewards.append(float(reward))
                done = terminated or truncated
            ret_list.append(discounted_returns(np.asarray(rewards), gamma))
            scores.append({k: float(info[k]) for k in METRIC_NAMES if k in info})
    finally:
        env.close()
    key = collection_key(teacher, env_kwargs, episodes, seed, gamma, frame_stack, action_repeat)
    return Demonstrations(np.stack(obs_list), np.stack(act_list),
                          np.concatenate(ret_list).astype(np.float32), scores, key)


def clone(model: Any, demos: Demonstrations, config: ImitationConfig, seed: int = 0
          ) -> dict[str, float]:
    """Fit ``model``'s policy (MultiDiscrete([3, 3]) PPO / A2C) to ``demos`` in place; the
    final epoch's losses and the training-set agreement per head."""
    import torch
    from torch.nn import functional as F

    policy = model.policy
    if tuple(getattr(model.action_space, "nvec", ())) != ACTION_NVEC:
        raise ConfigError(f"imitation needs the MultiDiscrete({list(ACTION_NVEC)}) action "
                          f"space, not {model.action_space}", field="imitation")
    gen = torch.Generator().manual_seed(int(seed))
    obs = torch.as_tensor(demos.obs)
    acts = torch.as_tensor(demos.actions, dtype=torch.long)
    returns = torch.as_tensor(demos.returns)
    weights = torch.tensor([1.0] + [float(config.intervention_weight)] * (ACTION_NVEC[1] - 1))
    opt = torch.optim.Adam(policy.parameters(), lr=float(config.learning_rate))
    policy.set_training_mode(True)
    n = len(obs)
    stats: dict[str, float] = {}
    for _ in range(int(config.epochs)):
        perm = torch.randperm(n, generator=gen)
        sums = np.zeros(3)
        for start in range(0, n, int(config.batch_size)):
            idx = perm[start:start + int(config.batch_size)]
            features = policy.extract_features(obs[idx])
            latent_pi, latent_vf = policy.mlp_extractor(features)
            logits = policy.action_net(latent_pi)
            gaze_logits, iv_logits = torch.split(logits, list(ACTION_NVEC), dim=1)
            gaze_loss = F.cross_entropy(gaze_logits, acts[idx, 0])
            iv_loss = F.cross_entropy(iv_logits, acts[idx, 1], weight=weights)
            value_loss = F.mse_loss(policy.value_net(latent_vf).flatten(), returns[idx])
            loss = gaze_loss + iv_loss + float(config.value_coef) * value_loss
            opt.zero_grad()
            loss.backward()
            opt.step()
            sums += len(idx) * np.array([gaze_loss.item(), iv_loss.item(), value_loss.item()])
        stats = dict(zip(("gaze_loss", "intervention_loss", "value_loss"), sums / n,
                         strict=True))
    policy.set_training_mode(False)
    with torch.no_grad():
        pred = np.asarray(policy.predict(demos.obs, deterministic=True)[0])
    teacher_iv = demos.actions[:, 1] != NO_INTERVENTION
    stats["gaze_agreement"] = float(np.mean(pred[:, 0] == demos.actions[:, 0]))
    stats["request_recall"] = (float(np.mean(pred[teacher_iv, 1] == demos.actions[teacher_iv, 1]))
                               if teacher_iv.any() else float("nan"))
    stats["requests_cloned"] = float(np.sum(pred[:, 1] != NO_INTERVENTION))
    stats["requests_teacher"] = float(np.sum(teacher_iv))
    return {k: float(v) for k, v in stats.items()}


def warm_start(model: Any, config: ImitationConfig, out_dir: Path, env_kwargs: Mapping[str, Any],
               seed: int, gamma: float, frame_stack: int, action_repeat: int,
               verbose: int = 0) -> dict[str, Any]:
    """Demonstrations (collected, or read back from ``out_dir``), cloning, the cloned model
    saved as ``out_dir/bc_model.zip``; what happened, also in ``out_dir/imitation.json``."""
    out_dir = Path(out_dir)
    path = out_dir / DEMONSTRATIONS
    key = collection_key(config.teacher, env_kwargs, int(config.episodes), seed, gamma,
                         frame_stack, action_repeat)
    demos = Demonstrations.load(path) if path.is_file() else None
    if demos is None or demos.key != key:  # none yet, or another collection's
        demos = collect_demonstrations(config.teacher, env_kwargs, int(config.episodes), seed,
                                       gamma, frame_stack, action_repeat)
        demos.save(path)
    stats = clone(model, demos, config, seed)
    model.save(out_dir / BC_MODEL)
    report = {"config": asdict(config),
              "teacher": demos.summary(), "clone": stats}
    (out_dir / "imitation.json").write_text(json.dumps(report, indent=2))
    if verbose:
        print(f"imitation: {json.dumps(report)}")
    return report
