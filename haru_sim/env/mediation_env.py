"""The HaruMediation Gymnasium environment (``haru_sim/Mediation-v0``): a thin shell.

As in dm_control, the physics (:class:`~haru_sim.env.physics.MediationPhysics`: the MuJoCo
robot, its motor loop, the gaze geometry and the people's animation) is kept apart from the
task (:class:`~haru_sim.env.task.MediationTask`: ground truth, perception, interaction
statistics, interventions, reward, observation and scoring; no MuJoCo). This module only draws
the episode, decodes actions, passes what the physics sensed to the task and builds the
Gymnasium spaces from :mod:`haru_sim.mediation.contract`.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle

from haru_sim.env.config import EnvConfig, load_config
from haru_sim.env.perception import Episode, make_perception
from haru_sim.env.physics import JOINT_ACTION_SIZE, MediationPhysics
from haru_sim.env.source import DialogueSource
from haru_sim.env.task import MediationTask, recording_truth, window_truth
from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import (
    ACTION_NVEC,
    OBS_BLOCKS,
    decode_discrete,
)
from haru_sim.mediation.scoring import GroundTruth, ScoringConfig
from haru_sim.robot.config import JOINTS

WINDOW_GRID_S = 0.2  # window starts: whole 50 Hz frames, 25 fps face frames and 20 Hz steps
#: The keys ``reset(options=...)`` accepts.
RESET_OPTIONS: tuple[str, ...] = ("dialogue_id", "start_s")


def observation_space(obs_mode: str) -> spaces.Space:
    """The observation space of ``obs_mode`` ("box" or "dict"), from the contract's blocks."""
    blocks = OrderedDict((name, spaces.Box(b.low_array(), b.high_array(), dtype=np.float32))
                         for name, b in OBS_BLOCKS.items())
    if obs_mode == "dict":
        return spaces.Dict(blocks)
    return spaces.Box(np.concatenate([b.low for b in blocks.values()]),
                      np.concatenate([b.high for b in blocks.values()]), dtype=np.float32)


def action_space(action_mode: str) -> spaces.Space:
    """The action space of ``action_mode`` ("multidiscrete", "discrete" or "joint")."""
    if action_mode == "multidiscrete":
        return spaces.MultiDiscrete(list(ACTION_NVEC))
    if action_mode == "discrete":
        return spaces.Discrete(int(np.prod(ACTION_NVEC)))
    return spaces.Box(-1.0, 1.0, shape=(JOINT_ACTION_SIZE,), dtype=np.float32)


def draw_episode(config: EnvConfig, source: DialogueSource, rng: np.random.Generator,
                 options: dict | None = None) -> tuple[Episode, int]:
    """The episode a reset starts and its number of control steps: a dialogue of the split
    drawn with ``rng`` (or ``dialogue_id``), a window of ``episode_seconds`` starting on a
    0.2 s grid (or at ``start_s``). Shared by the single and the vectorised environment."""
    cfg, opts = config, dict(options or {})
    unknown = sorted(set(opts) - set(RESET_OPTIONS))
    if unknown:
        raise ConfigError(f"unknown reset option(s) {', '.join(map(str, unknown))}; valid: "
                          f"{', '.join(RESET_OPTIONS)}")
    did = opts.get("dialogue_id", cfg.dialogue_id)
    if did is None:
        did = source.ids[int(rng.integers(len(source.ids)))]
    d = source.get(did)
    if cfg.episode_seconds is None:
        length = d.duration
    elif cfg.episode_seconds > d.duration + 1e-9:
        raise ConfigError(f"episode_seconds={cfg.episode_seconds:g} is longer than dialogue "
                          f"{d.id!r} of corpus {source.name} ({d.duration:.2f} s); "
                          "choose a shorter episode_seconds, or null for whole dialogues")
    else:
        length = cfg.episode_seconds
    n = int(math.floor(length / cfg.dt + 1e-9))
    length = n * cfg.dt
    if "start_s" in opts:
        start = float(opts["start_s"])
        if not 0 <= start <= d.duration - length + 1e-9:
            raise ConfigError(f"start_s={start} outside [0, {d.duration - length:.2f}]")
    else:
        slots = int(math.floor((d.duration - length) / WINDOW_GRID_S + 1e-9))
        start = int(rng.integers(slots + 1)) * WINDOW_GRID_S
    return Episode(d, start, length), n


def episode_truth(config: EnvConfig, episode: Episode, n_steps: int,
                  scoring: ScoringConfig) -> GroundTruth:
    """The ground truth an episode's task reads: open loop the window's, closed loop the
    recording's from the window start (:func:`~haru_sim.env.task.recording_truth`)."""
    if config.closed_loop:  # the recording to its end: the people's poses and perception too
        return recording_truth(episode, n_steps, config.control_hz, scoring)
    return window_truth(episode, n_steps, config.control_hz, scoring)


class HaruMediationEnv(gym.Env, EzPickle):
    """
    ## Description
    A Haru-like tabletop robot (MuJoCo) sits at the head of a table between two people, A on its
    left and B on its right, whose conversation is replayed from a recording. With
    ``response="closed_loop"`` (the default of every preset) the
    people respond to the robot by the rules of :mod:`haru_sim.env.response`: an onset that
    falls while the robot speaks waits for its end and a response gap; a robot that starts while
    someone speaks barges in (they go on); a prompt in a mutual silence is answered (the
    recording jumps to the addressee's next turn within a horizon) or not. Two clocks run,
    episode time and recording time; the clock map (played and held spans, skipped recording)
    is logged, and the people's animation, the voice activity the scorer reads and the
    perception follow it. ``response="open_loop"`` replays the recording as it was (the
    people never react; the scores and rewards of earlier versions). Through a turn-taking model (MM-VAP) the robot perceives
    who speaks and who is likely to speak next; it chooses where to look (A, B or the group)
    and, rarely, when to speak up to draw in the quieter person. It should look at whoever
    holds the floor, move its gaze to the next speaker before or as they start, and intervene
    only in real mediation opportunities (long mutual silences, or pauses while one person
    dominates), never into a pause that the speaker is about to end. Every policy is scored by
    the same code, :func:`haru_sim.mediation.scoring.score_episode`, on the episode's timeline.

    The environment is a shell over :class:`~haru_sim.env.physics.MediationPhysics` (MuJoCo)
    and :class:`~haru_sim.env.task.MediationTask` (everything else, testable without MuJoCo).
    Its spaces are built from :mod:`haru_sim.mediation.contract`, which names every column.

    Register with ``import haru_sim.env`` (or ``gym.register_envs(haru_sim.env)``), then
    ``gymnasium.make("haru_sim/Mediation-v0", preset="default", corpus=..., annotations=...)``.
    ``gymnasium.make_vec("haru_sim/Mediation-v0", num_envs=N,
    vectorization_mode="vector_entry_point", ...)`` steps N episodes at once in NumPy
    (:class:`haru_sim.env.vector.MediationVectorEnv`: the same episodes with kinematic motors;
    offline perception modes).

    ## Action Space
    ``action_mode="multidiscrete"`` (default): ``MultiDiscrete([3, 3])`` = (gaze target,
    intervention) (contract ``ACTION_NVEC``); gaze target 0 = A, 1 = B, 2 = group (the midpoint
    between the faces); intervention 0 = none, 1 = address A, 2 = address B. ``"discrete"``:
    ``Discrete(9)``, index = gaze * 3 + intervention (contract ``encode_discrete``).
    ``"joint"``: ``Box(-1, 1, (9,), float32)``: goals of the seven joints
    (``haru_sim.robot.JOINTS`` order: base_yaw, neck_tilt, eyes_tilt, eyes_roll, eyes_stroke,
    pupil_horizontal, pupil_vertical), -1..1 mapped linearly onto each joint's range and
    reached at the joints' speed limits; then "intervene" (> 0 starts one) and "addressee"
    (< 0 A, >= 0 B). An intervention lasts ``intervention_s``; one requested while the robot is
    already speaking is ignored (``info["intervention_ignored"] = True``). The gaze target and
    intervention apply from the start of the step.

    ## Observation Space
    ``obs_mode="box"`` (default): a flat ``Box`` of 31 float32, the concatenation of the
    ``"dict"`` mode's blocks in this order (contract ``OBS_BLOCKS`` names every column and its
    bounds; read values with ``contract.ObsView(obs)["p_future_B"]``, never by position):

    | block | n | columns |
    |---|---|---|
    | vap | 9 | va_prob_A, va_prob_B, p_now_A, p_now_B, p_future_A, p_future_B, p_bc_A, p_bc_B, p_silence (P(nobody speaks in the next 1.2 s)), as the perception produced them ``perception_latency_s`` ago |
    | interaction | 8 | speaking_share_A, speaking_share_B (last 60 s); floor_acquisitions_per_min_A, floor_acquisitions_per_min_B (clipped at 60); current_mutual_silence_s (clipped at 10); overlaps_per_min (clipped at 60); seconds_since_last_intervention (60 when none yet, clipped at 60); robot_speaking (0/1) |
    | quality | 5 | face_visible_A, face_visible_B (face inside the eye camera view and not dropped); audio_snr_A_db_60, audio_snr_B_db_60 (SNR in dB / 60: clean = 1, no audio = 0); perception_latency_s |
    | robot | 9 | gaze_on_A, gaze_on_B (the gaze ray within ``gaze_tolerance_deg`` of the face); base_yaw, neck_tilt, pupil_horizontal, pupil_vertical, each divided by the largest absolute value of its range (so in [-1, 1], 0 = home); gaze_target_A, gaze_target_B, gaze_target_group (the commanded target one-hot; all 0 in joint mode) |

    The first six interaction columns are :mod:`haru_sim.env.interaction` over the PERCEIVED
    voice activity (the delayed ``va_prob`` >= 0.5), so they are causal and lag like the
    perception. Perception modes (``perception``): see :mod:`haru_sim.env.perception`.

    ## Rewards
    The reward of a step is the sum of four terms (contract ``REWARD_TERMS``), each in
    ``info["reward_terms"]``:

    - ``gaze``: ``reward_gaze`` (1.0) per second (0.05 a step at 20 Hz) when, at the end of the
      step, the gaze is on a person whom the scorer counts as right (``scoring.expected_gaze``:
      the floor holder, or the next speaker in the anticipation window before a shift), less
      ``reward_gaze_baseline`` (0; 1 makes any static gaze earn zero over the window) times
      the share of the window in which that person is expected; plus ``reward_gaze_shift``
      (0) once per floor transfer whose new holder the gaze moves onto within the anticipation
      window or ``quick_shift_s`` after the onset; plus ``reward_false_shift`` (0) per arrival
      the scorer counts as a false gaze shift. Closed loop it is read from the recording at
      the recording time the step starts at: the conversation's future (who speaks next) is
      not known yet, so this approximates the scorer, which reads the simulated conversation
      once it has happened;
    - ``inappropriate``: ``reward_inappropriate`` (-1) for an intervention that the scorer's
      judge (``scoring.judge_intervention``) finds inappropriate: at once if someone speaks at
      its start (closed loop: a barge-in), else when its ``intervention_s`` has passed and
      someone started speaking during it (closed loop: an onset too soon after the robot's
      start to be held back, a collision; or the person NOT addressed was about to speak and
      had to wait, ``pre_empted``; the addressee waiting is the prompt working and costs
      nothing);
    - ``appropriate``: ``+reward_appropriate`` (1) when an intervention's ``intervention_s`` has
      passed and the judge finds it appropriate (none of the above, started in a mediation
      opportunity of the recording (closed loop: at its mapped recording time), addressed to
      the person the scorer expects); only the first one per opportunity earns it;
    - ``head_motion``: ``reward_head_motion`` (-0.01) per radian of hinge-joint travel in the
      step.

    Gaze terms are per second, the shift and intervention terms per event, head motion per
    radian (:mod:`haru_sim.env.reward` prices them, with array-friendly functions). The
    defaults reproduce the reward of earlier versions; the RL baselines (``agents/rl/*.yml``)
    set their own weights. The reward is a training signal, not the evaluation: the
    episode's scores are in the last step's ``info["episode_scores"]`` (docs/scoring.md).

    ## Starting State
    The robot in its home keyframe with the gaze target "group"; a dialogue of the split drawn
    with ``self.np_random`` (or ``dialogue_id``), and a window of ``episode_seconds`` whose start
    is drawn uniformly on a 0.2 s grid. ``reset(options={"dialogue_id": ..., "start_s": ...})``
    chooses both (other keys raise :class:`~haru_sim.errors.ConfigError` listing the valid
    ones). A dialogue shorter than ``episode_seconds`` raises ``ConfigError`` naming the
    dialogue, its duration and the option (``episode_seconds: null`` replays whole
    dialogues). The reset ``info`` holds ``time``, ``dialogue_id``, ``start_s``, ``looked_at``,
    ``robot_speaking`` and ``truth``: the episode's
    :class:`~haru_sim.mediation.scoring.GroundTruth` at the control rate, for reference
    policies that may read the answers (the ceiling); open loop the window's, closed loop the
    recording's from the window start (the conversation as it would go without the robot); and
    ``lookahead``, the task's :class:`~haru_sim.env.task.Lookahead` (what the scorer will read
    ahead, computed only when a policy asks).
    Face dropout, audio noise (live mode) and every other random draw come from
    ``self.np_random``, so the same seed gives the same episode and scores.

    ## Episode End
    Episodes never terminate early: they truncate (``truncated=True``) at the end of the window.
    The last step's ``info`` (contract ``FINAL_INFO_KEYS``) holds ``episode_scores``
    (``EpisodeScores.as_dict()``, with the closed-loop outcomes), ``timeline`` (the
    :class:`~haru_sim.mediation.scoring.EpisodeTimeline` at the control rate; closed loop the
    simulated voice activity and a ``ClosedLoopRecord``) and the clock map: ``spans`` (dicts
    ``t0, t1`` episode seconds, ``r0, r1`` recording seconds since the dialogue's start,
    ``kind`` "play" or "hold"; contiguous, episode time = played + held), ``skips`` (``t``,
    ``r0``, ``r1``, ``reason`` "answer" / "stopped", ``speaker``) and ``response_events``
    (``t``, ``kind``, ``speaker``, ``value``; kinds in ``haru_sim.mediation.outcomes``). Open
    loop: one play span, no skips, no events.
    Every step's ``info`` (contract ``STEP_INFO_KEYS``): ``reward_terms``, ``time`` (s since the
    window start), ``looked_at`` (-1 nobody, 0 A, 1 B), ``robot_speaking``,
    ``intervention_ignored``, ``dialogue_id``, ``recording_time`` (where the recording is at
    the end of the step, s since the dialogue's start).

    ## Arguments
    Keyword-only. ``preset`` (``envs/<name>.yaml`` or a path; default "default"),
    ``render_mode`` (None or "rgb_array"), and any field of
    :class:`haru_sim.env.config.EnvConfig`, which override the preset: ``corpus``, ``split``,
    ``dialogue_id``, ``episode_seconds``, ``swb_limit``, ``perception``, ``annotations``,
    ``model``, ``calibration`` (perception="calibrated": a point of assets/mmvap/calibrated), ``torch_threads``, ``control_hz`` (20; the period must be whole physics steps),
    ``perception_latency_s``, ``audio_snr_db``, ``face_dropout``, ``av_desync_s``,
    ``face_view_margin``, ``motor_speed_scale``, ``motor_rate_hz`` (100, or 20 for speed),
    ``physics`` ("mujoco" or "kinematic"), ``physics_timestep_s`` (MuJoCo's step, 0.01; 0.002
    is the MJCF's reference, see :class:`~haru_sim.env.physics.MediationPhysics` for the
    tolerance between them), ``gaze_tolerance_deg``, ``intervention_s``,
    ``scoring`` (other ``ScoringConfig`` fields), ``reward_gaze``, ``reward_gaze_baseline``, ``reward_gaze_shift``, ``reward_false_shift``,
    ``reward_appropriate``,
    ``reward_inappropriate``, ``reward_head_motion``, ``response`` ("closed_loop" /
    "open_loop"), ``response_params`` (``ResponseConfig`` fields), ``robot_self_noise_db``
    (closed loop, live perception: the robot's own voice on the people's microphones, dB
    below its level), ``obs_mode``, ``action_mode``,
    ``render_camera``, ``render_width``, ``render_height``. An unknown preset or parameter
    raises :class:`~haru_sim.errors.ConfigError` listing the valid ones.

    ## Version History
    - v0: initial version; closed loop (the people respond to the robot) the default, open
      loop kept as ``response="open_loop"``.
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
                                        view_margin=cfg.face_view_margin,
                                        timestep=cfg.physics_timestep_s)
        if cfg.torch_threads is not None and cfg.model is not None and cfg.perception in (
                "live", "va_only"):
            import torch

            torch.set_num_threads(cfg.torch_threads)
        perception = make_perception(
            cfg.perception, annotations=cfg.annotations, model=cfg.model,
            calibration=cfg.calibration,
            latency_s=cfg.perception_latency_s, audio_snr_db=cfg.audio_snr_db,
            face_dropout=cfg.face_dropout, av_desync_s=cfg.av_desync_s)
        self.task = MediationTask(cfg, perception, self.scoring_config)
        self.source = DialogueSource(cfg)
        self.dialogue_ids = self.source.ids
        self._renderer = None
        self.action_space = action_space(cfg.action_mode)
        self.observation_space = observation_space(cfg.obs_mode)
        self._episode: Episode | None = None

    @property
    def perception(self):
        return self.task.perception

    @property
    def people(self):
        return self.physics.people

    # -- episode ---------------------------------------------------------------------------------
    @property
    def episode(self) -> Episode | None:
        """The part of a dialogue the current episode replays (``dialogue``, ``start_s``,
        ``duration_s``), or None before the first reset. For videos and analyses."""
        return self._episode

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        cfg, rng = self.config, self.np_random
        self._episode, n = draw_episode(cfg, self.source, rng, options)
        d, start = self._episode.dialogue, self._episode.start_s
        truth = episode_truth(cfg, self._episode, n, self.scoring_config)
        sensed = self.physics.start_episode(d, start, truth.n, self.dt)
        self.task.reset(self._episode, truth, rng, sensed, gaze_target=self.physics.target,
                        n_steps=n)
        return self._observation(), {"time": 0.0, "dialogue_id": d.id, "start_s": start,
                                     "looked_at": sensed.looked_at, "robot_speaking": False,
                                     "truth": truth, "lookahead": self.task.lookahead}

    def _parse_action(self, action) -> tuple[int, np.ndarray | None, int]:
        """``(gaze target index, -1 in joint mode; joint goals or None; intervention 0/1/2)``."""
        mode = self.config.action_mode
        if mode == "multidiscrete":
            a = np.asarray(action).reshape(-1)
            return int(a[0]), None, int(a[1])
        if mode == "discrete":
            gaze, iv = decode_discrete(int(np.asarray(action).reshape(())))
            return gaze, None, iv
        a = np.clip(np.asarray(action, np.float64).reshape(-1), -1.0, 1.0)
        goals = self.physics.joint_goals(a[:len(JOINTS)])
        iv = 0 if a[len(JOINTS)] <= 0 else (1 if a[len(JOINTS) + 1] < 0 else 2)
        return -1, goals, iv

    def step(self, action):
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        task = self.task
        target, goals, iv = self._parse_action(action)
        k = task.step_index
        task.begin_step(target, iv)
        people_step, held = task.people_step() if task.conversation is not None else (None, False)
        sensed = self.physics.step(k, self.dt, gaze_target=None if goals is not None else target,
                                   joint_goals=goals, people_step=people_step,
                                   people_silent=held)
        out = task.end_step(sensed)
        return self._observation(), out.reward, False, out.truncated, out.info

    def _observation(self):
        if self.config.obs_mode == "dict":
            return self.task.observation()
        return self.task.flat_observation()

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
