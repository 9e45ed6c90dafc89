"""Which windows of each dialogue an evaluation plays: independent events, each counted once.

An episode replays a window of ``episode_seconds`` of a dialogue. Left to the environment, the
window's start is drawn from the episode's seed: on a corpus of 180 s dialogues and 60 s
windows, seeds 0 and 2 then replay windows that overlap by most of a minute, and the same
silence is counted as two "opportunity-episodes". So the evaluation chooses the windows
itself (:func:`plan_windows`):

- ``"disjoint"`` (the default of ``evaluate``, ``sweep`` and ``tune``): the dialogue tiled from
  its start into ``floor(duration / episode_seconds)`` windows that do not overlap (with
  ``episode_seconds: null``, the whole dialogue, one window). Every seed plays every window:
  seeds vary the noise and the people's responses, never which part of the recording is
  scored. ``max_windows`` keeps the first N windows of each dialogue (to spread a budget over
  more dialogues).
- ``"drawn"``: the environment draws the start from the seed (the earlier releases' episodes,
  kept so their results can be reproduced; windows may overlap).

The windows of one dialogue are not independent of each other either (the same two people);
the tables' intervals resample whole dialogues (:mod:`haru_sim.evaluation.bootstrap`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from haru_sim.errors import ConfigError, RecordingError

WINDOW_MODES: tuple[str, ...] = ("disjoint", "drawn")

#: dialogue id -> the window starts (seconds into the dialogue; None: drawn by the env)
Windows = dict[str, list[float | None]]


def check_mode(mode: str, option: str = "windows") -> str:
    if mode not in WINDOW_MODES:
        raise ConfigError(f"{option}={mode!r}; valid: {', '.join(WINDOW_MODES)}", field=option)
    return mode


def window_starts(duration_s: float, episode_s: float | None, dt: float) -> list[float]:
    """The starts of the disjoint windows of a dialogue of ``duration_s`` (the episode length
    rounded down to whole control steps of ``dt``, as the environment does)."""
    if episode_s is None:
        return [0.0]
    n = int(math.floor(episode_s / dt + 1e-9))
    length = n * dt
    if length <= 0:
        raise ConfigError(f"episode_seconds={episode_s} is shorter than one control step")
    k = int(math.floor(duration_s / length + 1e-9))
    return [round(i * length, 6) for i in range(k)]


def plan_windows(dialogues: Sequence[str], mode: str = "disjoint", *, preset: str = "default",
                 corpus: str | None = None, split: str = "test",
                 overrides: Mapping[str, Any] | None = None,
                 max_windows: int | None = None) -> Windows:
    """The windows each dialogue plays (see the module docstring). A dialogue shorter than one
    window gets none (it is left out; a :class:`~haru_sim.errors.ConfigError` when that leaves
    nothing); one that cannot be read gets one window, whose episodes then fail by name."""
    check_mode(mode)
    if max_windows is not None and (not isinstance(max_windows, int) or max_windows < 1):
        raise ConfigError(f"max_windows must be a positive integer, got {max_windows!r}",
                          field="max_windows")
    if mode == "drawn":
        return {d: [None] for d in dialogues}
    import gymnasium as gym

    import haru_sim.env  # noqa: F401  (registers ENV_ID)
    from haru_sim.mediation.contract import ENV_ID

    kw: dict[str, Any] = {**dict(overrides or {}), "split": split}
    if corpus is not None:
        kw["corpus"] = corpus
    env = gym.make(ENV_ID, disable_env_checker=True, preset=preset, **kw)
    try:
        base = env.unwrapped
        episode_s, dt = base.config.episode_seconds, base.dt
        out: Windows = {}
        for d in dialogues:
            try:
                duration = base.source.get(d).duration
            except RecordingError:
                # A session that cannot be read: one window, so that its episodes fail in
                # the workers and are named there while the others run.
                out[d] = [0.0]
                continue
            starts = window_starts(duration, episode_s, dt)
            # A dialogue shorter than one window has none: it is left out (evaluate lists it).
            out[d] = list(starts[:max_windows] if max_windows is not None else starts)
        if not any(out.values()):
            raise ConfigError(f"every dialogue is shorter than episode_seconds={episode_s:g}; "
                              "choose a shorter episode_seconds, or null for whole dialogues",
                              field="episode_seconds")
        return out
    finally:
        env.close()
