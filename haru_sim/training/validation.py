"""Validation while training, through the evaluation's episode runner.

Every ``eval_freq`` env steps (counted from 0, whatever step a resumed run began at) the
learner, as a :class:`~haru_sim.policies.learned.LearnedPolicy` over the model in memory, runs
the same validation episodes with :func:`haru_sim.evaluation.runner.run_episode`: the Dict
observation and multidiscrete action of every evaluation, the episode scores of the scoring
table. ``out_dir`` gets::

    eval/evaluations.npz    timesteps, results (returns) and ep_lengths, one row per
                            evaluation (SB3's EvalCallback format: rl plot reads it)
    eval/scores.jsonl       one line per episode and evaluation: step, dialogue, seed, return,
                            scores
    best/best_model.zip     the model with the best mean validation return so far

and the SB3 logger gets ``eval/mean_reward`` and ``eval/<metric>`` (the mean over the episodes
that measured it). A resumed run keeps the history up to its checkpoint, and its best return.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from haru_sim.evaluation.runner import dialogue_ids, run_episode
from haru_sim.evaluation.spec import FIXED_ENV, EpisodeSpec
from haru_sim.mediation.scoring import METRIC_NAMES
from haru_sim.policies.learned import LearnedPolicy

# Training-only keywords the episode spec sets itself (or the runner fixes).
_SPEC_KEYS = ("preset", "corpus", "split", "dialogue_id", *FIXED_ENV)
LEARNER = "learner"


def validation_specs(env_kwargs: Mapping[str, Any], split: str, n_episodes: int,
                     seed: int) -> list[EpisodeSpec]:
    """``n_episodes`` episodes of ``split`` in the training env settings: the split's
    dialogues in order, each with seed ``seed`` (then ``seed + 1`` for a second round, ...)."""
    preset = env_kwargs.get("preset", "default")
    corpus = env_kwargs.get("corpus")
    overrides = {k: v for k, v in env_kwargs.items() if k not in _SPEC_KEYS}
    ids = dialogue_ids(preset, corpus, split, overrides)
    if not ids:
        from haru_sim.errors import ConfigError

        raise ConfigError(f"the {split!r} split has no dialogues to validate on "
                          f"(set eval_freq to 0 to train without validation)", field="eval_split")
    return [EpisodeSpec(agent=LEARNER, dialogue_id=ids[i % len(ids)], seed=seed + i // len(ids),
                        preset=preset, corpus=corpus, split=split, env_overrides=overrides)
            for i in range(n_episodes)]


def run_validation(model: Any, specs: Sequence[EpisodeSpec]) -> list[dict[str, Any]]:
    """Each spec run by the model (deterministic actions): the runner's record plus
    ``"return"``, the sum of the rewards."""
    out = []
    for spec in specs:
        rewards: list[float] = []
        record = run_episode(spec, policy=LearnedPolicy.of_model(model, name=LEARNER),
                             on_step=lambda step, rewards=rewards: rewards.append(step.reward))
        out.append(record | {"return": float(np.sum(rewards))})
    return out


def make_validation_callback(out_dir: str | Path, specs: Sequence[EpisodeSpec], every: int,
                             start: int, verbose: int = 0, at_start: bool = False):
    """The callback described in the module doc; ``start``: the step the run began at;
    ``at_start``: a fresh run (``start`` 0) also validates before its first step (a learner
    that starts from a cloned policy: where it began)."""
    from stable_baselines3.common.callbacks import BaseCallback

    out = Path(out_dir)
    npz, jsonl = out / "eval" / "evaluations.npz", out / "eval" / "scores.jsonl"

    class RunnerValidation(BaseCallback):
        def _init_callback(self) -> None:
            self.next_eval = (start // every + 1) * every
            self.timesteps: list[int] = []
            self.returns: list[list[float]] = []
            self.lengths: list[list[int]] = []
            self.lines: list[str] = []
            self.best = -math.inf
            if start and npz.is_file():  # a resumed run: the history up to its checkpoint
                old = np.load(npz)
                keep = old["timesteps"] <= start
                self.timesteps = old["timesteps"][keep].tolist()
                self.returns = old["results"][keep].tolist()
                self.lengths = old["ep_lengths"][keep].tolist()
                if self.returns:
                    self.best = float(np.max(np.mean(self.returns, axis=1)))
                if jsonl.is_file():
                    self.lines = [x for x in jsonl.read_text().splitlines()
                                  if x.strip() and json.loads(x)["timesteps"] <= start]

        def _on_training_start(self) -> None:
            if at_start and start == 0 and not self.timesteps:
                self._evaluate()

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += every
                self._evaluate()
            return True

        def _evaluate(self) -> None:
            records = run_validation(self.model, specs)
            returns = [r["return"] for r in records]
            self.timesteps.append(int(self.num_timesteps))
            self.returns.append(returns)
            self.lengths.append([int(r["steps"]) for r in records])
            self.lines += [json.dumps({"timesteps": int(self.num_timesteps),
                                       "dialogue_id": r["dialogue_id"], "seed": r["seed"],
                                       "return": r["return"], "scores": r["scores"]})
                           for r in records]
            npz.parent.mkdir(parents=True, exist_ok=True)
            np.savez(npz, timesteps=self.timesteps, results=self.returns,
                     ep_lengths=self.lengths)
            jsonl.write_text("".join(x + "\n" for x in self.lines))
            mean = float(np.mean(returns))
            self.logger.record("eval/mean_reward", mean)
            for name in METRIC_NAMES:
                values = [r["scores"].get(name) for r in records]
                values = [float(v) for v in values if v is not None and np.isfinite(v)]
                if values:
                    self.logger.record(f"eval/{name}", float(np.mean(values)))
            if mean > self.best:
                self.best = mean
                (out / "best").mkdir(parents=True, exist_ok=True)
                self.model.save(out / "best" / "best_model.zip")
            if verbose:
                print(f"validation at {self.num_timesteps} steps: mean return {mean:.2f}")

    return RunnerValidation()
