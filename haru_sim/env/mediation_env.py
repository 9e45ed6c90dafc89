"""The HaruMediation Gymnasium environment (``haru_sim/Mediation-v0``).

The physics (:class:`MediationPhysics`: the MuJoCo robot, its motor loop and the gaze geometry)
is kept apart from the task (:class:`HaruMediationEnv`: the replayed dialogue, perception,
observation, reward and scoring), as in dm_control.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from haru_sim.dialogue.model import Dialogue
from haru_sim.env.config import EnvConfig, load_config, resolve_path
from haru_sim.env.interaction import COLUMNS as INTERACTION_STAT_COLUMNS
from haru_sim.env.interaction import InteractionConfig, InteractionTracker, interaction_stats
from haru_sim.env.people import PeopleAnimator
from haru_sim.env.perception import VAP_COLUMNS, Episode, make_perception
from haru_sim.errors import ConfigError
from haru_sim.mediation.scoring import (
    EpisodeTimeline,
    Intervention,
    expected_gaze,
    opportunities,
    score_episode,
)
from haru_sim.robot.config import JOINTS, RobotConfig
from haru_sim.robot.robot import GAZE_TARGETS, HaruRobot

INTERACTION_COLUMNS: tuple[str, ...] = (*INTERACTION_STAT_COLUMNS,
                                        "seconds_since_last_intervention", "robot_speaking")
QUALITY_COLUMNS: tuple[str, ...] = ("face_visible_A", "face_visible_B", "audio_snr_A_db/60",
                                    "audio_snr_B_db/60", "perception_latency_s")
ROBOT_COLUMNS: tuple[str, ...] = ("gaze_on_A", "gaze_on_B", "base_yaw", "neck_tilt",
                                  "pupil_horizontal", "pupil_vertical", "gaze_target_A",
                                  "gaze_target_B", "gaze_target_group")
#: Observation blocks in order (box mode concatenates them in this order).
OBS_BLOCKS: dict[str, tuple[str, ...]] = {"vap": VAP_COLUMNS, "interaction": INTERACTION_COLUMNS,
                                          "quality": QUALITY_COLUMNS, "robot": ROBOT_COLUMNS}
REWARD_TERMS: tuple[str, ...] = ("gaze", "appropriate", "inappropriate", "head_motion")
WINDOW_GRID_S = 0.2  # window starts: whole 50 Hz frames, 25 fps face frames and 20 Hz steps
_HINGES = ("base_yaw", "neck_tilt", "eyes_tilt", "eyes_roll")  # head travel counts hinges only
_OBS_JOINTS = ("base_yaw", "neck_tilt", "pupil_horizontal", "pupil_vertical")
_SILENCE_CLIP, _SINCE_CLIP, _RATE_CLIP = 10.0, 60.0, 60.0
_SWB_CACHE: dict[tuple[str, int | None], list[Dialogue]] = {}
_DIALOGUE_CACHE = 4


_STATS_HIGH = np.array([1.0, 1.0, _RATE_CLIP, _RATE_CLIP, _SILENCE_CLIP, _RATE_CLIP], np.float32)


def _clip_stats(stats: np.ndarray) -> np.ndarray:
    """Interaction statistics clipped to the observation bounds."""
    return np.minimum(stats, _STATS_HIGH)


class MediationPhysics:
    """The robot in its scene: gaze commands in, joint motion and gaze geometry out.

    ``physics="mujoco"`` runs the position servos in MuJoCo (``HaruRobot.advance``);
    ``"kinematic"`` puts the joints exactly on the controller's ramped, speed-limited
    setpoints every motor tick and only recomputes the kinematics (no dynamics), which is
    several times faster; the servos are critically damped and follow those ramps closely, so
    the gaze timing is nearly the same (the servo lag of a few ms is lost).
    """

    def __init__(self, *, speed_scale: float = 1.0, motor_rate_hz: float = 100.0,
                 mode: str = "mujoco", tolerance_deg: float = 5.0, view_margin: float = 0.0):
        self.robot = HaruRobot(RobotConfig(speed_scale=speed_scale, motor_rate_hz=motor_rate_hz))
        self.scene = self.robot.scene
        self.mode = mode
        self.tolerance_deg = tolerance_deg
        self.view_margin = view_margin
        idx = {n: i for i, n in enumerate(JOINTS)}
        self.hinges = np.array([idx[n] for n in _HINGES])
        self.obs_joints = np.array([idx[n] for n in _OBS_JOINTS])
        s = self.scene
        self.joint_scale = np.maximum(np.abs(s.lows), np.abs(s.highs))
        self._face_sites = np.array([s.people[k].face_site for k in ("A", "B")])
        # A face within tolerance_deg of the ray: cos(angle) >= cos(tolerance).
        self._cos_tol = math.cos(math.radians(tolerance_deg))
        self._half_h = math.tan(math.radians(s.model.cam_fovy[s.eye_camera]) / 2.0)
        self._half_w = self._half_h * 4.0 / 3.0  # the eye camera's 4:3 image (gaze.py)

    def reset(self) -> None:
        self.robot.reset()

    def forward(self) -> None:
        mujoco.mj_forward(self.scene.model, self.scene.data)

    def look_at(self, target: str) -> None:
        self.robot.look_at(target)

    def set_joint_goals(self, goals: np.ndarray) -> None:
        """Joint goals in ``JOINTS`` order; the controller ramps to them at the speed limits."""
        self.robot.look_at(None)
        c = self.robot.controller
        c.set_target(None)
        c.goal[:] = np.clip(goals, self.scene.lows, self.scene.highs)

    def advance(self, seconds: float) -> None:
        if self.mode == "mujoco":
            self.robot.advance(seconds)
            return
        r, s = self.robot, self.scene
        m, d = s.model, s.data
        for _ in range(r.ticks_for(seconds)):
            if r._target_name is not None:  # track the person's face where it is now
                r.controller.set_target(r.target_point(r._target_name))
            setpoint = r.controller.update(r.tick)
            d.qpos[s.qpos_adr] = np.clip(setpoint, s.lows, s.highs)
            d.qvel[s.dof_adr] = 0.0
            mujoco.mj_kinematics(m, d)
            mujoco.mj_camlight(m, d)
            d.time += r.tick

    def sense(self) -> tuple[int, tuple[bool, bool]]:
        """``(who the gaze is on: -1 / 0 = A / 1 = B, (face A in view, face B in view))``.

        The same geometry as ``haru_sim.robot.gaze.looked_at`` and ``face_in_eye_view`` for
        both faces at once (one pass over the site and camera poses; the tests compare them).
        """
        s = self.scene
        d = s.data
        faces = d.site_xpos[self._face_sites]  # (2, 3)
        origin = d.site_xpos[s.gaze_origin_site]
        ray = d.site_xpos[s.pupil_site] - origin
        to = faces - origin
        cos = (to @ ray) / (np.sqrt((to * to).sum(1)) * math.sqrt(ray @ ray))
        best = int(np.argmax(cos))
        who = best if cos[best] >= self._cos_tol else -1
        cam = s.eye_camera
        local = (faces - d.cam_xpos[cam]) @ d.cam_xmat[cam].reshape(3, 3)
        depth = -local[:, 2]
        depth = np.where(depth > 0, depth, np.nan)  # behind the camera: never in view
        limit = 1.0 - self.view_margin
        vis = ((np.abs(local[:, 0] / depth) <= limit * self._half_w)
               & (np.abs(local[:, 1] / depth) <= limit * self._half_h))
        return who, (bool(vis[0]), bool(vis[1]))

    def looked_at(self) -> int:
        return self.sense()[0]

    def faces_in_view(self) -> tuple[bool, bool]:
        return self.sense()[1]

    def joints(self) -> np.ndarray:
        return self.scene.data.qpos[self.scene.qpos_adr]


class HaruMediationEnv(gym.Env, EzPickle):
    """
    ## Description
    A Haru-like tabletop robot (MuJoCo) sits at the head of a table between two people, A on its
    left and B on its right, whose conversation is replayed from a recording, open loop (the
    people never react to the robot). Through a turn-taking model (MM-VAP) the robot perceives
    who speaks and who is likely to speak next; it chooses where to look (A, B or the group)
    and, rarely, when to speak up to draw in the quieter person. It should look at whoever
    holds the floor, move its gaze to the next speaker before or as they start, and intervene
    only in real mediation opportunities (long mutual silences, or pauses while one person
    dominates), never into a pause that the speaker is about to end. Every policy is scored by
    the same code, :func:`haru_sim.mediation.scoring.score_episode`, on the episode's timeline.

    Register with ``import haru_sim.env`` (or ``gym.register_envs(haru_sim.env)``), then
    ``gymnasium.make("haru_sim/Mediation-v0", preset="default", corpus=..., annotations=...)``.

    ## Action Space
    ``action_mode="multidiscrete"`` (default): ``MultiDiscrete([3, 3])`` = (gaze target,
    intervention); gaze target 0 = A, 1 = B, 2 = group (the midpoint between the faces);
    intervention 0 = none, 1 = address A, 2 = address B. ``"discrete"``: ``Discrete(9)``,
    index = gaze * 3 + intervention. ``"joint"``: ``Box(-1, 1, (9,), float32)``: goals of the
    seven joints (``haru_sim.robot.JOINTS`` order: base_yaw, neck_tilt, eyes_tilt, eyes_roll,
    eyes_stroke, pupil_horizontal, pupil_vertical), -1..1 mapped linearly onto each joint's
    range and reached at the joints' speed limits; then "intervene" (> 0 starts one) and
    "addressee" (< 0 A, >= 0 B). An intervention lasts ``intervention_s``; one requested while
    the robot is already speaking is ignored (``info["intervention_ignored"] = True``). The gaze
    target and intervention apply from the start of the step.

    ## Observation Space
    ``obs_mode="box"`` (default): a flat ``Box`` of 30 float32, the concatenation of the
    ``"dict"`` mode's blocks in this order (``OBS_BLOCKS`` names every column):

    | block | n | columns |
    |---|---|---|
    | vap | 8 | va_prob_A, va_prob_B, p_now_A, p_now_B, p_future_A, p_future_B, p_bc_A, p_bc_B, as the perception produced them ``perception_latency_s`` ago |
    | interaction | 8 | speaking_share_A, _B (last 60 s); floor_acquisitions_per_min_A, _B (clipped at 60); current_mutual_silence_s (clipped at 10); overlaps_per_min (clipped at 60); seconds_since_last_intervention (60 when none yet, clipped at 60); robot_speaking (0/1) |
    | quality | 5 | face_visible_A, _B (face inside the eye camera view and not dropped); audio_snr_A_db/60, audio_snr_B_db/60 (clean = 1, no audio = 0); perception_latency_s |
    | robot | 9 | gaze_on_A, gaze_on_B (the gaze ray within ``gaze_tolerance_deg`` of the face); base_yaw, neck_tilt, pupil_horizontal, pupil_vertical, each divided by the largest absolute value of its range (so in [-1, 1], 0 = home); gaze_target one-hot (A, B, group; all 0 in joint mode) |

    The first six interaction columns are :mod:`haru_sim.env.interaction` over the PERCEIVED
    voice activity (the delayed ``va_prob`` >= 0.5), so they are causal and lag like the
    perception. Perception modes (``perception``): see :mod:`haru_sim.env.perception`.

    ## Rewards
    The reward of a step is the sum of four terms, each in ``info["reward_terms"]``:

    - ``gaze``: ``+reward_gaze`` (0.05) when, at the end of the step, the gaze is on a person
      whom the scorer counts as right (``scoring.expected_gaze``: the floor holder, or the next
      speaker in the anticipation window before a shift);
    - ``inappropriate``: ``reward_inappropriate`` (-1) for an intervention that turns out
      inappropriate (``score_episode``'s rule): at once if someone speaks at its start, else
      when its ``intervention_s`` has passed and someone started speaking during it;
    - ``appropriate``: ``+reward_appropriate`` (1) when an intervention's ``intervention_s`` has
      passed without a collision and it started in a mediation opportunity, addressed to the
      person the scorer expects; only the first one per opportunity earns it;
    - ``head_motion``: ``reward_head_motion`` (-0.01) per radian of hinge-joint travel in the
      step.

    The reward uses what the recording shows (like the scorer); it is a training signal, not
    the evaluation: the episode's scores are in the last step's ``info["episode_scores"]``.

    ## Starting State
    The robot in its home keyframe with the gaze target "group"; a dialogue of the split drawn
    with ``self.np_random`` (or ``dialogue_id``), and a window of ``episode_seconds`` whose start
    is drawn uniformly on a 0.2 s grid. ``reset(options={"dialogue_id": ..., "start_s": ...})``
    chooses both. Face dropout, audio noise (live mode) and every other random draw come from
    ``self.np_random``, so the same seed gives the same episode and scores.

    ## Episode End
    Episodes never terminate early: they truncate (``truncated=True``) at the end of the window.
    The last step's ``info`` holds ``episode_scores`` (``EpisodeScores.as_dict()``) and
    ``timeline`` (the :class:`~haru_sim.mediation.scoring.EpisodeTimeline` at the control rate).
    Every step's ``info``: ``reward_terms``, ``time`` (s since the window start), ``looked_at``
    (-1 nobody, 0 A, 1 B), ``robot_speaking``, ``intervention_ignored``, ``dialogue_id``.

    ## Arguments
    Keyword-only. ``preset`` (``envs/<name>.yaml`` or a path; default "default"),
    ``render_mode`` (None or "rgb_array"), and any field of
    :class:`haru_sim.env.config.EnvConfig`, which override the preset: ``corpus``, ``split``,
    ``dialogue_id``, ``episode_seconds``, ``swb_limit``, ``perception``, ``annotations``,
    ``model``, ``torch_threads``, ``control_hz`` (20; the period must be whole 2 ms physics steps),
    ``perception_latency_s``, ``audio_snr_db``, ``face_dropout``, ``av_desync_s``,
    ``face_view_margin``, ``motor_speed_scale``, ``motor_rate_hz`` (100, or 20 for speed),
    ``physics`` ("mujoco" or "kinematic"), ``gaze_tolerance_deg``, ``intervention_s``,
    ``scoring`` (other ``ScoringConfig`` fields), ``reward_gaze``, ``reward_appropriate``,
    ``reward_inappropriate``, ``reward_head_motion``, ``obs_mode``, ``action_mode``,
    ``render_camera``, ``render_width``, ``render_height``. An unknown preset or parameter
    raises :class:`~haru_sim.errors.ConfigError` listing the valid ones.

    ## Version History
    - v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, *, preset: str = "default", render_mode: str | None = None,
                 **params: Any):
        EzPickle.__init__(self, preset=preset, render_mode=render_mode, **params)
        self.config: EnvConfig = load_config(preset, **params)
        cfg = self.config
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode={render_mode!r}; valid: None, 'rgb_array'")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": cfg.control_hz}
        self.scoring_config = cfg.scoring_config()
        self.dt = cfg.dt
        self.physics = MediationPhysics(speed_scale=cfg.motor_speed_scale,
                                        motor_rate_hz=cfg.motor_rate_hz, mode=cfg.physics,
                                        tolerance_deg=cfg.gaze_tolerance_deg,
                                        view_margin=cfg.face_view_margin)
        self.people = PeopleAnimator(self.physics.scene)
        if cfg.torch_threads is not None and cfg.model is not None and cfg.perception in (
                "live", "va_only"):
            import torch

            torch.set_num_threads(cfg.torch_threads)
        self.perception = make_perception(
            cfg.perception, annotations=cfg.annotations, model=cfg.model,
            latency_s=cfg.perception_latency_s, audio_snr_db=cfg.audio_snr_db,
            face_dropout=cfg.face_dropout, av_desync_s=cfg.av_desync_s)
        self._open_corpus()
        self._renderer = None
        self._dialogues: OrderedDict[str, Dialogue] = OrderedDict()

        self.action_space = self._make_action_space()
        blocks = self._obs_block_spaces()
        self._dict_space = spaces.Dict(blocks)
        if cfg.obs_mode == "dict":
            self.observation_space = self._dict_space
        else:
            low = np.concatenate([b.low for b in blocks.values()])
            high = np.concatenate([b.high for b in blocks.values()])
            self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._episode: Episode | None = None

    # -- spaces ----------------------------------------------------------------------------------
    def _make_action_space(self) -> spaces.Space:
        mode = self.config.action_mode
        if mode == "multidiscrete":
            return spaces.MultiDiscrete([3, 3])
        if mode == "discrete":
            return spaces.Discrete(9)
        return spaces.Box(-1.0, 1.0, shape=(len(JOINTS) + 2,), dtype=np.float32)

    @staticmethod
    def _obs_block_spaces() -> OrderedDict[str, spaces.Box]:
        def box(low, high):
            return spaces.Box(np.array(low, np.float32), np.array(high, np.float32),
                              dtype=np.float32)

        return OrderedDict(
            vap=box([0.0] * 8, [1.0] * 8),
            interaction=box([0.0] * 8, [1, 1, _RATE_CLIP, _RATE_CLIP, _SILENCE_CLIP, _RATE_CLIP,
                                        _SINCE_CLIP, 1]),
            quality=box([0, 0, -1, -1, 0], [1, 1, 1, 1, 10]),
            robot=box([0, 0, -1, -1, -1, -1, 0, 0, 0], [1.0] * 9),
        )

    # -- dialogues -------------------------------------------------------------------------------
    def _open_corpus(self) -> None:
        cfg = self.config
        self._corpus = None
        if str(cfg.corpus).startswith("swb:"):
            from haru_sim.dialogue.switchboard import load_swb_split

            split = str(cfg.corpus)[4:]
            key = (split, cfg.swb_limit)
            if key not in _SWB_CACHE:
                _SWB_CACHE[key] = list(load_swb_split(split, limit=cfg.swb_limit))
            self._swb = {d.id: d for d in _SWB_CACHE[key]}
            self.dialogue_ids = sorted(self._swb)
        else:
            from haru_sim.dialogue.corpus import Corpus

            self._corpus = Corpus.open(resolve_path(cfg.corpus))
            split = "validation" if cfg.split == "val" else cfg.split
            self.dialogue_ids = list(self._corpus.splits.get(split, []))
        if cfg.dialogue_id is not None:
            known = self._corpus.sessions if self._corpus is not None else self.dialogue_ids
            if cfg.dialogue_id not in known:
                raise ConfigError(f"dialogue_id {cfg.dialogue_id!r} is not in corpus "
                                  f"{cfg.corpus}; e.g. {', '.join(self.dialogue_ids[:5])}")
        elif not self.dialogue_ids:
            raise ConfigError(f"corpus {cfg.corpus} has no dialogues in split {cfg.split!r}")

    def _dialogue(self, dialogue_id: str) -> Dialogue:
        if self._corpus is None:
            return self._swb[dialogue_id]
        if dialogue_id not in self._dialogues:
            self._dialogues[dialogue_id] = self._corpus[dialogue_id]
            while len(self._dialogues) > _DIALOGUE_CACHE:
                self._dialogues.popitem(last=False)
        self._dialogues.move_to_end(dialogue_id)
        return self._dialogues[dialogue_id]

    # -- episode ---------------------------------------------------------------------------------
    @property
    def episode(self) -> Episode | None:
        """The part of a dialogue the current episode replays (``dialogue``, ``start_s``,
        ``duration_s``), or None before the first reset. For videos and analyses."""
        return self._episode

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        cfg, rng, opts = self.config, self.np_random, options or {}
        did = opts.get("dialogue_id", cfg.dialogue_id)
        if did is None:
            did = self.dialogue_ids[int(rng.integers(len(self.dialogue_ids)))]
        known = self._corpus.sessions if self._corpus is not None else self.dialogue_ids
        if did not in known:
            raise ConfigError(f"dialogue_id {did!r} is not in corpus {self.config.corpus}; "
                              f"e.g. {', '.join(self.dialogue_ids[:5])}")
        d = self._dialogue(did)
        length = d.duration if cfg.episode_seconds is None else min(cfg.episode_seconds, d.duration)
        n = int(math.floor(length / self.dt + 1e-9))
        length = n * self.dt
        if "start_s" in opts:
            start = float(opts["start_s"])
            if not 0 <= start <= d.duration - length + 1e-9:
                raise ConfigError(f"start_s={start} outside [0, {d.duration - length:.2f}]")
        else:
            slots = int(math.floor((d.duration - length) / WINDOW_GRID_S + 1e-9))
            start = int(rng.integers(slots + 1)) * WINDOW_GRID_S
        self._episode = Episode(d, start, length)
        self._n = n

        # Ground truth at the control rate: what the scorer and the reward read.
        va = d.window(start, start + length).va_frames(cfg.control_hz)
        self._va = np.zeros((n, 2), np.float32)
        self._va[:min(n, len(va))] = va[:n]
        active = self._va > 0.5
        self._expected = expected_gaze(self._va, cfg.control_hz, self.scoring_config)
        self._opportunities = opportunities(self._va, cfg.control_hz, self.scoring_config)
        self._onsets = np.zeros((n, 2), bool)
        self._onsets[1:] = active[1:] & ~active[:-1]
        self._iv_frames = int(round(self.scoring_config.intervention_s * cfg.control_hz))

        p = self.perception
        p.reset(self._episode, rng)
        hz = p.frame_hz
        self._frames_done = np.floor((np.arange(n + 1) * self.dt) * hz + 1e-9).astype(np.int64)
        n_frames = p.n_frames(self._episode)
        icfg = InteractionConfig(frame_rate=hz)
        if p.offline:
            self._stats = _clip_stats(interaction_stats(p.rows[:, :2], icfg))
            self._tracker = None
        else:
            self._stats = np.zeros((n_frames, 6), np.float32)
            self._tracker = InteractionTracker(icfg)
            self._tracked = 0

        self.physics.reset()
        self.people.prepare(d, start, n, self.dt)
        self.people.apply(0)
        self.physics.forward()
        self.physics.look_at("group")
        self._target = 2
        self._step = 0
        self._interventions: list[Intervention] = []
        self._pending: list[tuple[int, Intervention]] = []
        self._covered: set[int] = set()
        self._speaking_until = -math.inf
        self._gaze = np.full(n, -1, np.int8)
        self._head_travel = 0.0
        self._q = self.physics.joints().copy()
        self._gaze_now, self._in_view = self.physics.sense()
        return self._observation(), {"time": 0.0, "dialogue_id": d.id, "start_s": start,
                                     "looked_at": self._gaze_now, "robot_speaking": False}

    def _parse_action(self, action) -> tuple[int | None, np.ndarray | None, int]:
        """``(gaze target index or None, joint goals or None, intervention 0/1/2)``."""
        mode = self.config.action_mode
        if mode == "multidiscrete":
            a = np.asarray(action).reshape(-1)
            return int(a[0]), None, int(a[1])
        if mode == "discrete":
            a = int(np.asarray(action).reshape(()))
            return a // 3, None, a % 3
        a = np.clip(np.asarray(action, np.float64).reshape(-1), -1.0, 1.0)
        s = self.physics.scene
        goals = s.lows + (a[:len(JOINTS)] + 1.0) * 0.5 * (s.highs - s.lows)
        iv = 0 if a[len(JOINTS)] <= 0 else (1 if a[len(JOINTS) + 1] < 0 else 2)
        return None, goals, iv

    def step(self, action):
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        if self._step >= self._n:
            raise RuntimeError("the episode has ended (truncated): call reset()")
        cfg, k = self.config, self._step
        t0 = k * self.dt
        target, goals, iv = self._parse_action(action)
        terms = dict.fromkeys(REWARD_TERMS, 0.0)

        ignored = False
        if iv:
            if t0 < self._speaking_until - 1e-9:
                ignored = True
            else:
                intervention = Intervention(start=t0, addressee=iv - 1)
                self._interventions.append(intervention)
                self._speaking_until = t0 + self.scoring_config.intervention_s
                if (self._va[k] > 0.5).any():  # someone speaks at its start: known at once
                    terms["inappropriate"] += cfg.reward_inappropriate
                else:
                    self._pending.append((k, intervention))

        # Physics: people in their recorded pose, the robot moving for one control period.
        self.people.apply(k)
        if goals is not None:
            self.physics.set_joint_goals(goals)
            self._target = -1
        elif target != self._target:
            self.physics.look_at(GAZE_TARGETS[target])
            self._target = target
        self.physics.advance(self.dt)

        gaze, self._in_view = self.physics.sense()
        self._gaze[k] = gaze
        q = self.physics.joints()
        travel = float(np.abs(q[self.physics.hinges] - self._q[self.physics.hinges]).sum())
        self._q = q.copy()
        self._head_travel += travel
        self._gaze_now = gaze
        self._step = k + 1
        done = self._frames_done[self._step]
        self.perception.advance(int(done), self._in_view)
        if self._tracker is not None:
            rows = self.perception.rows
            while self._tracked < min(done, len(self._stats)):
                self._stats[self._tracked] = _clip_stats(self._tracker.update(rows[self._tracked, :2]))
                self._tracked += 1

        if gaze >= 0 and self._expected[k, gaze]:
            terms["gaze"] = cfg.reward_gaze
        terms["head_motion"] = cfg.reward_head_motion * travel
        truncated = self._step >= self._n
        self._settle_interventions(terms, final=truncated)

        info: dict[str, Any] = {"reward_terms": terms, "time": self._step * self.dt,
                                "looked_at": gaze, "robot_speaking": self._robot_speaking(),
                                "intervention_ignored": ignored,
                                "dialogue_id": self._episode.dialogue.id}
        if truncated:
            timeline = EpisodeTimeline(va=self._va, gaze=self._gaze.copy(),
                                       interventions=list(self._interventions),
                                       frame_rate=cfg.control_hz, head_travel=self._head_travel)
            info["timeline"] = timeline
            info["episode_scores"] = score_episode(timeline, self.scoring_config).as_dict()
        obs = self._observation()
        return obs, float(sum(terms.values())), False, truncated, info

    def _settle_interventions(self, terms: dict[str, float], final: bool) -> None:
        """Reward the interventions whose outcome is known (the scorer's rule, same frames)."""
        keep = []
        for f, iv in self._pending:
            end = f + self._iv_frames  # the collision window is frames f+1 .. end-1
            if not final and self._step < end:
                keep.append((f, iv))
                continue
            if self._onsets[f + 1:min(self._n, end)].any():
                terms["inappropriate"] += self.config.reward_inappropriate
                continue
            for j, o in enumerate(self._opportunities):
                if o.start <= iv.start < o.end:
                    if iv.addressee == o.addressee and j not in self._covered:
                        self._covered.add(j)
                        terms["appropriate"] += self.config.reward_appropriate
                    break
        self._pending = keep

    def _robot_speaking(self) -> bool:
        return self._step * self.dt < self._speaking_until - 1e-9

    def _observation(self):
        t = self._step * self.dt
        done = int(self._frames_done[self._step])
        vap = self.perception.observe(done)
        if done > 0:
            stats = self._stats[min(done, len(self._stats)) - 1]
        else:
            stats = np.array([0.5, 0.5, 0.0, 0.0, 0.0, 0.0], np.float32)
        since = (_SINCE_CLIP if not self._interventions
                 else min(t - self._interventions[-1].start, _SINCE_CLIP))
        interaction = np.empty(8, np.float32)
        interaction[:6] = stats
        interaction[6] = since
        interaction[7] = float(self._robot_speaking())
        quality = self.perception.quality(t, self._in_view)
        ph = self.physics
        robot = np.zeros(9, np.float32)
        if self._gaze_now >= 0:
            robot[self._gaze_now] = 1.0
        robot[2:6] = np.clip(self._q[ph.obs_joints] / ph.joint_scale[ph.obs_joints], -1, 1)
        if self._target >= 0:
            robot[6 + self._target] = 1.0
        if self.config.obs_mode == "dict":
            return OrderedDict(vap=vap.astype(np.float32), interaction=interaction,
                               quality=quality, robot=robot)
        return np.concatenate([vap, interaction, quality, robot]).astype(np.float32, copy=False)

    # -- rendering -------------------------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from haru_sim.robot.render import SceneRenderer

            self._renderer = SceneRenderer(self.physics.scene)
        c = self.config
        return self._renderer.render(c.render_camera, width=c.render_width, height=c.render_height)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
