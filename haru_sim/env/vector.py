"""The vectorised ``haru_sim/Mediation-v0``: N episodes stepped at once, in NumPy.

    import gymnasium as gym
    import haru_sim.env
    envs = gym.make_vec("haru_sim/Mediation-v0", num_envs=64,
                        vectorization_mode="vector_entry_point", preset="default")

:class:`MediationVectorEnv` is a :class:`gymnasium.vector.VectorEnv` (Gymnasium's vector API:
``single_observation_space``, ``single_action_space``, batched spaces, infos as arrays with
``_key`` masks). Its sub-environments are the single environment's episodes
(:class:`~haru_sim.env.mediation_env.HaruMediationEnv`, same arguments, same presets): with
the same seeds they give the same observations, rewards, ends and final scores (a test checks
it, open and closed loop), with one difference, the motors:

- **Motors.** Every robot runs the *kinematic* motor model
  (:class:`~haru_sim.env.physics.BatchedKinematicRobot`: the look-at controller and the
  speed-limited setpoint ramps of ``physics="kinematic"``, the chain's kinematics in NumPy)
  whatever the ``physics`` option says; ``motor_rate_hz`` is honoured. Against the single
  environment's ``physics="kinematic"`` the values agree to floating-point rounding
  (observations within 1e-6, rewards within 1e-9). Against the default MuJoCo position
  servos, which follow the same ramps a few milliseconds behind, whom the gaze is on agrees
  in about 98.5 % of the steps of whole random-gaze episodes, at 100 and 20 Hz motor ticks;
  joints agree at rest and on slow pursuits (median difference under 1 % of a range) and
  differ during saccades, where the servo trails the ramp (``tests/env/test_vector.py``
  asserts at least 97 %, a median under 0.01 and a maximum under 0.5).
- **Compiled motor loop.** With numba installed (``pip install haru-sim[fast]``) the motor
  ticks and the gaze geometry of all N robots run in one compiled loop
  (:mod:`haru_sim.env.kinematic_kernel`, the same arithmetic as the NumPy path, which is used
  without numba; the two agree to 1e-12, a test): about six times less time per step at
  N = 64 and 100 Hz motor ticks. The first vector env of a machine compiles it (seconds;
  numba caches the result on disk).
- **What is vectorised.** The motors and gaze geometry of all N robots, the gaze and
  head-motion reward (the single env's functions, :mod:`haru_sim.env.reward`, on arrays),
  the observation's blocks and the infos. What stays per sub-environment is the single
  environment's own :class:`~haru_sim.env.task.MediationTask`, called only for what needs
  it, so the judge, the response rules and the scores are the single environment's code:
  open loop, an intervention's start and its verdict (the perception rows, statistics and
  expected gaze are known at reset; a request while the robot speaks is ignored without
  it); closed loop, also each step's response rules (``begin_step``), the perception and
  the statistics over the mapped rows (``perceive``, ``perceived``) and the reward's frame.
  The reward's per-episode state (the transfers whose shift bonus is paid, whom the gaze was
  on) is kept in arrays. Episode ends (the scores) and resets are per sub-environment too.
- **Perception.** The offline modes (precomputed, oracle, va_only, calibrated); ``live`` (a
  model run frame by frame) is refused with a :class:`~haru_sim.errors.ConfigError`: use
  the single environment, or one per process.

**Autoreset.** ``autoreset_mode`` ``AutoresetMode.NEXT_STEP`` (the default, Gymnasium's) or
``AutoresetMode.SAME_STEP``. Next step: the step that ends an episode returns its last
observation and the final info (``episode_scores``, ``timeline``, the clock map, masked by
``_episode_scores`` ...); the next ``step`` resets that sub-environment (its action is
ignored; reward 0, ``terminated`` / ``truncated`` False, the reset info). Same step: the
ending step already returns the next episode's first observation, with the ended one's in
``infos["final_obs"]`` and its info in ``infos["final_info"]``. A sub-environment's later
resets continue its own generator (``reset(seed=s)`` seeds sub-environment ``i`` with
``s + i``; a list gives one seed each), as a single environment reset with ``seed=None``.
``reset(options=...)`` takes the single environment's options for every sub-environment and
``reset_mask`` (which ones to reset).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from haru_sim.env.config import EnvConfig, load_config
from haru_sim.env.mediation_env import (
    action_space,
    draw_episode,
    episode_truth,
    observation_space,
)
from haru_sim.env.perception import FACE_FPS, make_perception
from haru_sim.env.physics import BatchedKinematicRobot, MediationPhysics
from haru_sim.env.reward import (
    RewardWeights,
    false_shift_reward,
    gaze_reward,
    head_motion_reward,
    shift_reward,
)
from haru_sim.env.source import DialogueSource
from haru_sim.env.task import OBSERVED_JOINTS, MediationTask
from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import (
    ACTION_NVEC,
    CLEAN_SNR_DB,
    GAZE_TARGETS,
    INTERACTION_BLOCK,
    NEUTRAL_STATS,
    NEUTRAL_VAP_ROW,
    OBS_BLOCKS,
    QUALITY_BLOCK,
    REWARD_TERMS,
    ROBOT_BLOCK,
    SINCE_CLIP_S,
    SPEAKERS,
    STEP_INFO_KEYS,
    flat_slice,
)
from haru_sim.robot.config import JOINTS

_GROUP = GAZE_TARGETS.index("group")
_NEVER = np.iinfo(np.int64).max  # a step count never reached
_N_STATS = len(NEUTRAL_STATS)
_SINCE = INTERACTION_BLOCK.index("seconds_since_last_intervention")
_ROBOT_SPEAKING = INTERACTION_BLOCK.index("robot_speaking")
_LATENCY = QUALITY_BLOCK.index("perception_latency_s")


def _columns(block, names: list[str]) -> slice | list[int]:
    """Where ``names`` lie in ``block``: a slice when adjacent and in order."""
    idx = [block.index(c) for c in names]
    return slice(idx[0], idx[-1] + 1) if idx == list(range(idx[0], idx[-1] + 1)) else idx


_FACE_COLUMNS = _columns(QUALITY_BLOCK, [f"face_visible_{s}" for s in SPEAKERS])
_SNR_COLUMNS = _columns(QUALITY_BLOCK, [f"audio_snr_{s}_db_60" for s in SPEAKERS])
_GAZE_COLUMNS = _columns(ROBOT_BLOCK, [f"gaze_on_{s}" for s in SPEAKERS])
_JOINT_COLUMNS = _columns(ROBOT_BLOCK, list(OBSERVED_JOINTS))
_TARGET_SLICE = _columns(ROBOT_BLOCK, [f"gaze_target_{t}" for t in GAZE_TARGETS])
_PEOPLE = np.arange(len(SPEAKERS))
_TARGETS = np.arange(len(GAZE_TARGETS))


def _autoreset_mode(mode: AutoresetMode | str) -> AutoresetMode:
    """``AutoresetMode`` of an enum member, its value ("NextStep") or its name ("next_step")."""
    valid = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
    for m in valid:
        if mode is m or (isinstance(mode, str) and mode.lower().replace("_", "") in (
                m.value.lower(), m.name.lower().replace("_", ""))):
            return m
    raise ConfigError(f"autoreset_mode={mode!r}; valid: next_step, same_step")


class MediationVectorEnv(VectorEnv):
    """N episodes of ``haru_sim/Mediation-v0`` at once (module docstring).

    Args:
        num_envs: how many sub-environments.
        preset, **params: as :class:`~haru_sim.env.mediation_env.HaruMediationEnv`
            (``render_mode`` must stay None: the vector env does not render).
        autoreset_mode: ``AutoresetMode.NEXT_STEP`` (default) or ``SAME_STEP``.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, *, preset: str = "default",
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, **params: Any):
        if int(num_envs) < 1:
            raise ConfigError(f"num_envs must be >= 1, got {num_envs}")
        if render_mode is not None:
            raise ConfigError(f"render_mode={render_mode!r}: the vector env does not render; "
                              "use the single environment for videos")
        mode = _autoreset_mode(autoreset_mode)
        self.config: EnvConfig = load_config(preset, **params)
        cfg = self.config
        if cfg.perception == "live":
            raise ConfigError("perception='live' runs a model frame by frame and is not "
                              "vectorised; use the single environment (gym.make), or "
                              "perception precomputed / oracle / va_only / calibrated")
        self.num_envs = n = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode,
                         "render_fps": cfg.control_hz}
        self.render_mode = None
        self.dt = cfg.dt
        self.scoring_config = cfg.scoring_config()
        self.physics = MediationPhysics(speed_scale=cfg.motor_speed_scale,
                                        motor_rate_hz=cfg.motor_rate_hz, mode="kinematic",
                                        tolerance_deg=cfg.gaze_tolerance_deg,
                                        view_margin=cfg.face_view_margin,
                                        timestep=cfg.physics_timestep_s)
        self.robots = BatchedKinematicRobot(self.physics, n)
        self.source = DialogueSource(cfg)
        self.tasks = [MediationTask(cfg, self._perception(), self.scoring_config)
                      for _ in range(n)]
        # One per-dialogue cache of perception rows for all sub-environments (as large as
        # theirs together): a dialogue's annotation is read once, not once per sub-env.
        caches = [t.perception._cache for t in self.tasks if hasattr(t.perception, "_cache")]
        if caches:
            caches[0].size *= len(caches)
            for t in self.tasks:
                t.perception._cache = caches[0]
        self.single_observation_space = observation_space(cfg.obs_mode)
        self.single_action_space = action_space(cfg.action_mode)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._episodes: list[Any] = [None] * n
        # Per sub-environment, per episode (padded to the longest): the people's faces per
        # pose step, and open loop the rows the observation reads.
        self._faces = np.zeros((n, 1, 2, 3))
        self._n_poses = np.ones(n, np.int64)
        self._vap = np.zeros((n, 1, len(NEUTRAL_VAP_ROW)), np.float32)
        self._stats = np.zeros((n, 1, _N_STATS), np.float32)
        self._expected = np.zeros((n, 1, 2), bool)
        self._baseline = np.zeros((n, 2))
        self._weights = RewardWeights.of(cfg)
        self._previous = np.full(n, -1, np.int64)  # whom the gaze was on (the arrival terms)
        self._shift_index = np.full((n, 1), -1, np.int64)
        self._shift_target = np.full((n, 1), -1, np.int64)
        self._claimed = np.zeros((n, 1), bool)  # per transfer: its shift bonus paid
        self._false_arrival = np.zeros((n, 1, 2), bool)
        self._frames_done = np.zeros((n, 2), np.int64)
        self._face_drop = np.zeros((n, 1, 2), bool)
        self._snr = np.zeros(n, np.float32)
        self._latency = np.zeros(n, np.float32)
        self._steps = np.ones(n, np.int64)  # episode length (control steps)
        self._k = np.zeros(n, np.int64)  # step index
        self._start = np.zeros(n)
        self._gaze = np.full((n, 1), -1, np.int8)
        self._travel = np.zeros(n)
        self._last_iv = np.full(n, np.nan)  # start of the last intervention (s)
        self._speaking_until = np.full(n, -np.inf)
        self._target = np.full(n, _GROUP, np.int64)
        self._pending = np.zeros(n, bool)
        self._settle_at = np.full(n, _NEVER)  # step count to settle at
        self._ended = np.zeros(n, bool)  # ended at the last step (next-step autoreset)
        self._dialogue_ids = np.empty(n, object)
        self._envs = np.arange(n)
        self._closed = cfg.closed_loop
        self._path = "closed" if self._closed else "open"
        self._obs = self._empty_obs()
        # The blocks' views, taken once (the buffer is never replaced; steps return copies).
        self._views = {name: (self._obs[name] if isinstance(self._obs, dict)
                              else self._obs[:, flat_slice(name)]) for name in OBS_BLOCKS}

    def _perception(self):
        c = self.config
        return make_perception(c.perception, annotations=c.annotations, model=c.model,
                               calibration=c.calibration, latency_s=c.perception_latency_s,
                               audio_snr_db=c.audio_snr_db, face_dropout=c.face_dropout,
                               av_desync_s=c.av_desync_s)

    # -- reset -----------------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict | None = None) -> tuple[Any, dict[str, Any]]:
        n = self.num_envs
        opts = dict(options or {})
        mask = np.asarray(opts.pop("reset_mask", np.ones(n, bool)), bool)
        if mask.shape != (n,):
            raise ConfigError(f"reset_mask must have {n} booleans, got shape {mask.shape}")
        if seed is None or isinstance(seed, (list, tuple, np.ndarray)):
            seeds = [None] * n if seed is None else list(seed)
            if len(seeds) != n:
                raise ConfigError(f"reset(seed=...) got {len(seeds)} seeds for {n} envs")
        else:
            seeds = [int(seed) + i for i in range(n)]
        infos: dict[str, Any] = {}
        for i in np.flatnonzero(mask):
            infos = self._add_info(infos, self._reset_env(int(i), seeds[i], opts), int(i))
        self._ended[mask] = False
        return self._copy_obs(), infos

    def _reset_env(self, i: int, seed: int | None, options: dict | None) -> dict[str, Any]:
        cfg = self.config
        if seed is not None or self._rngs[i] is None:
            self._rngs[i] = seeding.np_random(seed)[0]
        rng = self._rngs[i]
        episode, n = draw_episode(cfg, self.source, rng, options)
        self._episodes[i] = episode
        d, start = episode.dialogue, episode.start_s
        truth = episode_truth(cfg, episode, n, self.scoring_config)
        faces = self.physics.people.face_track(d, start, truth.n, self.dt)
        self._put("_faces", i, faces)
        self._n_poses[i] = len(faces)
        self.robots.reset(i, faces[0])
        sensed = self.robots.sensed(i)
        task = self.tasks[i]
        task.reset(episode, truth, rng, sensed, gaze_target=_GROUP, n_steps=n)
        p = task.perception
        self._steps[i], self._k[i], self._start[i] = n, 0, start
        self._put("_frames_done", i, np.asarray(task._frames_done, np.int64))
        self._put("_gaze", i, np.full(n, -1, np.int8))
        self._travel[i] = 0.0
        self._last_iv[i] = np.nan
        self._speaking_until[i] = -np.inf
        self._target[i] = _GROUP
        self._pending[i] = False
        self._settle_at[i] = _NEVER
        self._dialogue_ids[i] = d.id
        self._put("_face_drop", i, p._face_drop)
        snr = 0.0 if not p._has_audio else min(max(
            (CLEAN_SNR_DB if p.audio_snr_db is None else min(p.audio_snr_db, CLEAN_SNR_DB))
            / CLEAN_SNR_DB, -1.0), 1.0)
        self._snr[i], self._latency[i] = snr, p.latency_s
        if self._path == "open":  # the observation's rows, known at reset (index 0: nothing yet)
            self._put("_vap", i, np.concatenate([NEUTRAL_VAP_ROW[None], p.rows]))
            self._put("_stats", i, np.concatenate([NEUTRAL_STATS[None], task._stats]))
        ref = task.reward.ref  # the reward's arrays (closed loop: the recording's)
        self._put("_expected", i, ref.expected)
        self._baseline[i] = ref.baseline
        self._previous[i] = -1
        if self._weights.gaze_shift:
            self._put("_shift_index", i, ref.shift_index)
            self._put("_shift_target", i, ref.shift_target)
            claimed = np.zeros(int(ref.shift_index.max(initial=-1)) + 2, bool)
            self._put("_claimed", i, claimed)
            self._claimed[i] = False
        if self._weights.false_shift:
            self._put("_false_arrival", i, ref.false_arrival)
        self._write_obs(i, task.observation_blocks())
        return {"time": 0.0, "dialogue_id": d.id, "start_s": start,
                "looked_at": sensed.looked_at, "robot_speaking": False, "truth": truth}

    def _put(self, name: str, i: int, values: np.ndarray) -> None:
        """Row ``i`` of the padded per-episode array ``name`` (grown when needed)."""
        arr = getattr(self, name)
        if len(values) > arr.shape[1]:
            grown = np.zeros((arr.shape[0], len(values)) + arr.shape[2:], arr.dtype)
            grown[:, :arr.shape[1]] = arr
            setattr(self, name, grown)
            arr = grown
        arr[i, :len(values)] = values

    # -- step ------------------------------------------------------------------------------------
    def step(self, actions) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        n, dt = self.num_envs, self.dt
        reset_now = self._ended.copy() if self.autoreset_mode == AutoresetMode.NEXT_STEP \
            else np.zeros(n, bool)
        live = ~reset_now
        gaze, goals, iv = self._parse(actions)
        k = self._k.copy()
        terms = {t: np.zeros(n) for t in REWARD_TERMS}
        ignored = np.zeros(n, bool)
        # Which parts go through each sub-environment's task (module docstring): open loop
        # only an intervention's start and its verdict; closed loop also the response rules
        # and the perception.
        path = self._path
        closed = live if path == "closed" else np.zeros(n, bool)
        pose = np.minimum(k, self._n_poses - 1)
        own: dict[int, dict[str, float]] = {}  # per env, the terms its task priced this step
        if path == "open":
            speaking = k * dt < self._speaking_until - 1e-9
            ignored = live & (iv > 0) & speaking  # a request while the robot speaks
            for i in np.flatnonzero(live & (iv > 0) & ~speaking):
                self._start_intervention(int(i), int(k[i]), int(iv[i]), own)
        for i in np.flatnonzero(closed):
            task = self.tasks[i]
            ignored[i] = task.begin_step(int(gaze[i]), int(iv[i]))
            own[int(i)] = task._terms
            if task.conversation is not None:
                step, _held = task.people_step()  # faces: the held mouth does not move them
                pose[i] = min(max(step, 0), self._n_poses[i] - 1)
            self._speaking_until[i] = task._speaking_until
            if task.interventions:
                self._last_iv[i] = task.interventions[-1].start
            if task._pending or self._pending[i]:
                self._pending[i] = bool(task._pending)
                self._settle_at[i] = self._next_settle(task)
        self._target = gaze.copy()  # the commanded target (-1 in joint mode)
        faces = self._faces[self._envs, pose]
        looked, in_view, travel, joints = self.robots.step(gaze, goals, faces, dt)
        self._travel[live] += travel[live]
        self._gaze[live, k[live]] = looked[live]
        k1 = k + 1
        self._k[live] = k1[live]
        truncated = live & (k1 >= self._steps)
        t_now = k1 * dt
        self._fast_obs(t_now, looked, in_view, joints)
        finals: dict[int, dict[str, Any]] = {}  # the final info keys of the episodes ending
        frames = k.copy()  # the ground-truth frame each gaze reward reads
        vap, inter = self._block("vap"), self._block("interaction")
        for i in np.flatnonzero(closed):  # the task's end of step, but the reward
            task = self.tasks[i]
            task._gaze[k[i]] = looked[i]
            task._head_travel = self._travel[i]
            task.step_index = int(k1[i])
            task.perceive((bool(in_view[i, 0]), bool(in_view[i, 1])))
            vap[i], inter[i, :_N_STATS] = task.perceived()
            frames[i] = task.reward_frame(int(k[i]))
        self._fast_rewards(live, frames, looked, travel, terms)
        due = live & ((k1 >= self._settle_at) | (truncated & self._pending))
        for i in np.flatnonzero(due):
            self._settle(int(i), int(k1[i]), own)
        for i, priced in own.items():
            for t in ("appropriate", "inappropriate"):
                terms[t][i] = priced[t]
        rewards = np.zeros(n)  # the single env sums its terms in REWARD_TERMS order
        for t in REWARD_TERMS:
            rewards = rewards + terms[t]
        for i in np.flatnonzero(truncated):
            task = self.tasks[i]
            task._gaze[:] = self._gaze[i, :self._steps[i]]
            task._head_travel = float(self._travel[i])
            task.step_index = int(self._steps[i])
            finals[int(i)] = task.final_info()
        infos = self._step_infos(live, closed, terms, t_now, looked, ignored)
        terminated = np.zeros(n, bool)
        obs = self._copy_obs()
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            for i, final in finals.items():
                infos = self._add_info(infos, final, i)
            for i in np.flatnonzero(reset_now):
                infos = self._add_info(infos, self._reset_env(int(i), None, None), int(i))
        else:  # same step: the ended episode's obs and info aside, the next one's first obs
            for i, final in finals.items():
                info = {key: (infos[key][i] if key != "reward_terms" else
                              {t: infos[key][t][i] for t in REWARD_TERMS})
                        for key in STEP_INFO_KEYS}
                infos = self._add_info(infos, {"final_obs": self._obs_of(obs, i),
                                               "final_info": {**info, **final}}, i)
                infos = self._add_info(infos, self._reset_env(i, None, None), i)
        if reset_now.any() or (finals and self.autoreset_mode == AutoresetMode.SAME_STEP):
            obs = self._copy_obs()
        self._ended = truncated.copy()
        return obs, rewards, terminated, truncated, infos

    def _next_settle(self, task: MediationTask) -> int:
        """The step count at which ``task`` next tries to settle a pending intervention: when
        the first one's ``intervention_s`` has passed (``MediationTask._settle``), or the next
        step once that has come and its verdict was still unknown."""
        if not task._pending:
            return _NEVER
        span = task.truth.intervention_frames
        due = min(int(round(iv.start / self.dt)) + span for iv in task._pending)
        return max(due, task.step_index + 1)

    def _parse(self, actions) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """``(gaze targets (n,), joint goals (n, 7) or None, interventions (n,))``."""
        n, mode = self.num_envs, self.config.action_mode
        if mode == "multidiscrete":
            a = np.asarray(actions).reshape(n, 2).astype(np.int64)
            return a[:, 0], None, a[:, 1]
        if mode == "discrete":
            a = np.asarray(actions).reshape(n).astype(np.int64)
            return a // ACTION_NVEC[1], None, a % ACTION_NVEC[1]
        a = np.clip(np.asarray(actions, np.float64).reshape(n, -1), -1.0, 1.0)
        m = len(JOINTS)
        goals = self.physics.joint_goals(a[:, :m])
        iv = np.where(a[:, m] <= 0, 0, np.where(a[:, m + 1] < 0, 1, 2))
        return np.full(n, -1, np.int64), goals, iv

    def _fast_rewards(self, live, frames, looked, travel, terms) -> None:
        """The ``gaze`` and ``head_motion`` terms (``EpisodeReward.step`` for every
        sub-environment at once, by the same functions of :mod:`haru_sim.env.reward`): the
        tracking credit at ground-truth frame ``frames``, the shift bonus (each transfer paid
        once) and the false-shift cost for a gaze that has just arrived on someone."""
        rows = np.flatnonzero(live)
        w, f, on = self._weights, frames[rows], looked[rows]
        gaze = gaze_reward(on, self._expected[rows, f], self._baseline[rows], w, self.dt)
        arrived = np.where(on != self._previous[rows], on, -1)
        self._previous[rows] = on
        if w.gaze_shift:
            k = self._shift_index[rows, f]
            unclaimed = (k >= 0) & ~self._claimed[rows, np.maximum(k, 0)]
            bonus = np.where((arrived >= 0) & unclaimed,
                             shift_reward(arrived, self._shift_target[rows, f], w), 0.0)
            paid = bonus != 0
            self._claimed[rows[paid], k[paid]] = True
            gaze = gaze + bonus
        if w.false_shift:
            gaze = gaze + false_shift_reward(arrived, self._false_arrival[rows, f], w)
        terms["gaze"][rows] = gaze
        terms["head_motion"][rows] = head_motion_reward(travel[rows], w)

    def _start_intervention(self, i: int, k: int, intervention: int,
                            own: dict[int, dict[str, float]]) -> None:
        """Sub-environment ``i`` starts an intervention at step ``k`` (the robot is silent):
        its task logs and judges it (``MediationTask._intervene``), pricing into ``own[i]``."""
        task = self.tasks[i]
        task.step_index = k
        task._intervene(intervention, own.setdefault(i, dict.fromkeys(REWARD_TERMS, 0.0)))
        self._speaking_until[i] = task._speaking_until
        self._last_iv[i] = task.interventions[-1].start
        self._pending[i] = bool(task._pending)
        self._settle_at[i] = self._next_settle(task)

    def _settle(self, i: int, steps_done: int, own: dict[int, dict[str, float]]) -> None:
        """The verdicts of sub-environment ``i``'s pending interventions that are due after
        ``steps_done`` steps (``MediationTask._settle``), priced into ``own[i]``."""
        task = self.tasks[i]
        task.step_index = steps_done
        task._settle(own.setdefault(i, dict.fromkeys(REWARD_TERMS, 0.0)))
        self._pending[i] = bool(task._pending)
        self._settle_at[i] = self._next_settle(task)

    # -- observation -----------------------------------------------------------------------------
    def _empty_obs(self):
        n = self.num_envs
        if self.config.obs_mode == "dict":
            return {name: np.zeros((n, len(b)), np.float32) for name, b in OBS_BLOCKS.items()}
        return np.zeros((n, sum(len(b) for b in OBS_BLOCKS.values())), np.float32)

    def _block(self, name: str) -> np.ndarray:
        """A writable ``(n, len(block))`` view of block ``name`` in the observation buffer."""
        return self._views[name]

    def _write_obs(self, i: int, blocks: tuple[np.ndarray, ...]) -> None:
        for name, values in zip(OBS_BLOCKS, blocks, strict=True):
            self._block(name)[i] = values

    def _fast_obs(self, t, looked, in_view, joints) -> None:
        """Every sub-environment's observation with array operations (open loop, as
        ``MediationTask.observation_blocks``; closed loop only the blocks that do not read the
        perception, overwritten by the task's for the envs it stepped; an env reset in this
        step is overwritten by its reset observation)."""
        envs = self._envs
        k1 = np.minimum(self._k, self._frames_done.shape[1] - 1)
        if self._path == "open":
            done = self._frames_done[envs, k1]
            self._block("vap")[:] = self._vap[envs, done]
            stats = self._stats[envs, np.minimum(done, self._stats.shape[1] - 1)]
            self._block("interaction")[:, :_N_STATS] = stats
        inter = self._block("interaction")
        # No intervention yet (NaN): fmin gives the clip, as the single env's 60 s.
        inter[:, _SINCE] = np.fmin(t - self._last_iv, SINCE_CLIP_S)
        inter[:, _ROBOT_SPEAKING] = t < self._speaking_until - 1e-9
        quality = self._block("quality")
        drop_k = np.floor(t * FACE_FPS + 1e-9).astype(np.int64) - 1
        drop_k = np.minimum(np.maximum(drop_k, 0), self._face_drop.shape[1] - 1)
        quality[:, _FACE_COLUMNS] = in_view & ~self._face_drop[envs, drop_k]
        quality[:, _SNR_COLUMNS] = self._snr[:, None]
        quality[:, _LATENCY] = self._latency
        robot = self._block("robot")
        robot[:, _GAZE_COLUMNS] = looked[:, None] == _PEOPLE
        robot[:, _JOINT_COLUMNS] = joints
        robot[:, _TARGET_SLICE] = self._target[:, None] == _TARGETS

    def _copy_obs(self):
        if isinstance(self._obs, dict):
            return {k: v.copy() for k, v in self._obs.items()}
        return self._obs.copy()

    @staticmethod
    def _obs_of(obs, i: int):
        if isinstance(obs, dict):
            return {k: v[i].copy() for k, v in obs.items()}
        return obs[i].copy()

    # -- infos -----------------------------------------------------------------------------------
    def _step_infos(self, live, slow, terms, t, looked, ignored) -> dict[str, Any]:
        """The single env's every-step info keys as arrays, masked by ``live``."""
        speaking = t < self._speaking_until - 1e-9
        recording = self._start + t
        for i in np.flatnonzero(slow):
            recording[i] = self.tasks[i].recording_time
        values = {"reward_terms": {**terms, **{f"_{k}": live.copy() for k in terms}},
                  "time": t, "looked_at": looked.astype(np.int64),
                  "robot_speaking": speaking, "intervention_ignored": ignored,
                  "dialogue_id": self._dialogue_ids.copy(), "recording_time": recording}
        out: dict[str, Any] = {}
        for key in STEP_INFO_KEYS:
            out[key] = values[key]
            out[f"_{key}"] = live.copy()
        return out

    def close_extras(self, **kwargs: Any) -> None:
        self.tasks = []
