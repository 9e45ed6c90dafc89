"""Every parameter of the mediation environment, in one dataclass, loaded from a preset.

A preset is a YAML file ``envs/<name>.yaml`` (``haru_sim.paths.ENVS_DIR``) holding a mapping of
:class:`EnvConfig` fields; fields it leaves out keep the dataclass defaults. Constructor
keyword arguments override the preset::

    cfg = load_config("noisy_room", audio_snr_db=0.0)

An unknown preset or field is a :class:`~haru_sim.errors.ConfigError` that lists the valid
names; so is a value out of range (``EnvConfig.validate``).

Paths (``corpus``, ``annotations``, ``model``) that are relative are looked up in the current
folder first, then under the repository root (``haru_sim.paths.REPO_ROOT``), so the shipped
presets work from anywhere. ``corpus`` may also be ``"swb:val"`` / ``"swb:train"``: the
Switchboard calls in ``haru_sim.dialogue.switchboard.swb_root()`` (voice activity only).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from haru_sim import configs
from haru_sim.env.response import RESPONSE_MODES, ResponseConfig
from haru_sim.errors import ConfigError
from haru_sim.mediation.scoring import ScoringConfig
from haru_sim.paths import ASSETS_DIR, ENVS_DIR, REPO_ROOT

PHYSICS_TIMESTEP = 0.002  # the MJCF's timestep: the reference the default's tolerance is against
PERCEPTION_MODES = ("precomputed", "live", "oracle", "va_only", "calibrated")
OBS_MODES = ("box", "dict")
ACTION_MODES = ("multidiscrete", "discrete", "joint")
PHYSICS_MODES = ("mujoco", "kinematic")
SPLITS = ("train", "validation", "val", "test")
# How an error names the values given on top of the preset (``--set``, env keyword arguments).
OVERRIDES_SOURCE = "overrides (--set)"
_WHAT = "environment parameter"


@dataclass
class EnvConfig:
    """Parameters of :class:`haru_sim.env.HaruMediationEnv` (see its docstring for their use).

    Data: ``corpus`` (folder or "swb:val"/"swb:train"), ``split``, ``dialogue_id`` (None: drawn
    at reset), ``episode_seconds`` (None: the whole dialogue), ``swb_limit`` (how many
    Switchboard calls to read).
    Perception: ``perception`` mode, ``annotations`` folder (precomputed), ``model`` file
    (live: default the shipped ``assets/mmvap/silero_prob_audio`` model; va_only optional), ``calibration`` (calibrated: a point of assets/mmvap/calibrated
    or a JSON file), ``torch_threads`` (live / va_only models: set
    ``torch.set_num_threads`` to this when not None; one thread is fastest for frame-at-a-time
    inference, and several threads on a busy machine stall), ``perception_latency_s``, ``audio_snr_db`` (None = clean),
    ``face_dropout`` (probability per face frame and person), ``av_desync_s`` (video behind
    audio, seconds; live mode), ``face_view_margin`` (fraction of the eye camera's half-view
    trimmed on every side before a face counts as in view).
    Robot: ``control_hz``, ``motor_speed_scale``, ``motor_rate_hz`` (100 Hz, or 20 Hz for speed),
    ``physics`` ("mujoco" dynamics, or "kinematic": joints set to the ramped setpoints, no
    dynamics; faster), ``physics_timestep_s`` (MuJoCo's timestep, 10 ms: one physics step per
    100 Hz motor tick; 0.002 is the MJCF's reference, which the 10 ms servos follow within the
    tolerances of ``haru_sim.env.physics``; motor ticks and the control period must be whole
    physics steps), ``gaze_tolerance_deg``.
    Task: ``intervention_s``, ``scoring`` (other :class:`ScoringConfig` fields), the reward
    weights ``reward_*`` (:mod:`haru_sim.env.reward`: terms, scales, defaults).
    People: ``response`` ("closed_loop": the people respond to the robot by the rules of
    :mod:`haru_sim.env.response`; "open_loop": the recording replays as it was, the scores and
    rewards of earlier versions), ``response_params`` (fields of
    :class:`~haru_sim.env.response.ResponseConfig`, type-checked, unknown keys named),
    ``robot_self_noise_db`` (closed loop, live perception: the level of the robot's own voice
    on the people's close-talk microphones relative to its level, -12 dB by default; a
    documented choice, not a measurement: a robot a metre away is heard well below a wearer
    a few centimetres from their microphone, but clearly).
    Spaces and rendering: ``obs_mode``, ``action_mode``, ``render_camera``, ``render_width``,
    ``render_height``.
    """

    corpus: str = "corpora/synth60"
    split: str = "train"
    dialogue_id: str | None = None
    episode_seconds: float | None = 60.0
    swb_limit: int | None = 200
    perception: str = "precomputed"
    annotations: str | None = "corpora/synth60/annotations"
    model: Any = None
    calibration: str | None = None
    torch_threads: int | None = 1
    control_hz: float = 20.0
    perception_latency_s: float = 0.0
    audio_snr_db: float | None = None
    face_dropout: float = 0.0
    av_desync_s: float = 0.0
    face_view_margin: float = 0.0
    motor_speed_scale: float = 1.0
    motor_rate_hz: float = 100.0
    physics: str = "mujoco"
    physics_timestep_s: float = 0.01
    gaze_tolerance_deg: float = 5.0
    intervention_s: float = 1.0
    scoring: dict = field(default_factory=dict)
    # The reward weights (haru_sim/env/reward.py has the table): per second on an expected
    # person (0.05 a step at 20 Hz); the share of the recording's floor-share baseline taken
    # off it (1: a static gaze earns nothing); per floor transfer reached in time; per false
    # gaze shift (the scorer's: onto someone who neither holds nor soon takes the floor); per judged
    # intervention; per radian of head travel. These defaults are the reward of earlier
    # versions; agents/rl/*.yml turn the baseline and the shift term on.
    reward_gaze: float = 1.0
    reward_gaze_baseline: float = 0.0
    reward_gaze_shift: float = 0.0
    reward_false_shift: float = 0.0
    reward_appropriate: float = 1.0
    reward_inappropriate: float = -1.0
    reward_head_motion: float = -0.01
    response: str = "closed_loop"
    response_params: dict = field(default_factory=dict)
    robot_self_noise_db: float = -12.0
    obs_mode: str = "box"
    action_mode: str = "multidiscrete"
    render_camera: str = "scene"
    render_width: int = 640
    render_height: int = 480

    # -- derived -----------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        return 1.0 / self.control_hz

    @property
    def physics_steps_per_control(self) -> int:
        return int(round(self.dt / self.physics_timestep_s))

    def scoring_config(self) -> ScoringConfig:
        """The scorer's parameters: ``scoring`` type-checked, with ``intervention_s``."""
        return configs.from_mapping(ScoringConfig, {**self.scoring,
                                                    "intervention_s": self.intervention_s},
                                    source="scoring", what="scoring option")

    def response_config(self) -> ResponseConfig:
        """The response rules' parameters: ``response_params`` type-checked and range-checked
        (:class:`haru_sim.env.response.ResponseConfig`)."""
        return configs.from_mapping(ResponseConfig, dict(self.response_params),
                                    source="response_params", what="response parameter"
                                    ).validate()

    @property
    def closed_loop(self) -> bool:
        return self.response == "closed_loop"

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def validate(self) -> EnvConfig:
        """Raise ConfigError for a value out of range; returns self."""
        def choice(name: str, valid: tuple[str, ...]) -> None:
            if getattr(self, name) not in valid:
                raise ConfigError(f"{name}={getattr(self, name)!r} is not valid; choose from "
                                  f"{', '.join(valid)}")

        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"{f.name} must be a finite number, got {value}", field=f.name)
        for name in ("swb_limit", "torch_threads"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1 or null, got {getattr(self, name)}",
                                  field=name)
        if not self.gaze_tolerance_deg > 0:
            raise ConfigError(f"gaze_tolerance_deg must be > 0, got {self.gaze_tolerance_deg}",
                              field="gaze_tolerance_deg")
        choice("perception", PERCEPTION_MODES)
        choice("obs_mode", OBS_MODES)
        choice("action_mode", ACTION_MODES)
        choice("physics", PHYSICS_MODES)
        choice("split", SPLITS)
        choice("response", RESPONSE_MODES)
        self.response_config()  # types and ranges now, not at the first reset
        step = self.physics_timestep_s
        if not 0 < step <= 0.05:
            raise ConfigError(f"physics_timestep_s must be in (0, 0.05], got {step}",
                              field="physics_timestep_s")
        if not self.control_hz > 0 or not _whole(self.dt / step):
            raise ConfigError(f"control_hz={self.control_hz}: the control period must be a whole "
                              f"number of {step * 1000:g} ms physics steps")
        tick = 1.0 / self.motor_rate_hz if self.motor_rate_hz > 0 else math.inf
        if not (_whole(tick / step) and _whole(self.dt / tick)):
            raise ConfigError(f"motor_rate_hz={self.motor_rate_hz}: a motor tick must be a whole "
                              f"number of physics steps and the control period ({self.dt:g} s) a "
                              "whole number of ticks (at 20 Hz control: 20 or 100 Hz)")
        if self.perception_latency_s > 10.0:
            raise ConfigError(f"perception_latency_s must be <= 10, got {self.perception_latency_s}")
        for name in ("perception_latency_s", "av_desync_s", "face_view_margin"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.face_dropout <= 1.0:
            raise ConfigError(f"face_dropout must be in [0, 1], got {self.face_dropout}")
        if not self.motor_speed_scale > 0:
            raise ConfigError(f"motor_speed_scale must be > 0, got {self.motor_speed_scale}")
        if not self.intervention_s > 0:
            raise ConfigError(f"intervention_s must be > 0, got {self.intervention_s}")
        if self.episode_seconds is not None and self.episode_seconds < 2 * self.dt:
            raise ConfigError(f"episode_seconds must be at least two control steps, got "
                              f"{self.episode_seconds}")
        valid_scoring = {f.name for f in fields(ScoringConfig)} - {"intervention_s"}
        unknown = sorted(set(self.scoring) - valid_scoring)
        if unknown:
            raise ConfigError(f"unknown scoring option(s) {', '.join(unknown)}; valid: "
                              f"{', '.join(sorted(valid_scoring))} (intervention_s is its own "
                              "parameter)")
        scoring = self.scoring_config()  # types now, not at the first episode's score
        bad = [f.name for f in fields(scoring) if not (math.isfinite(getattr(scoring, f.name))
                                                       and getattr(scoring, f.name) >= 0)]
        if bad:
            raise ConfigError(f"scoring: {bad[0]} must be a finite number >= 0, got "
                              f"{getattr(scoring, bad[0])}", field="scoring")
        if self.perception == "calibrated" and self.calibration is None:
            raise ConfigError("perception='calibrated' needs calibration= (a point of "
                              "assets/mmvap/calibrated, e.g. noxi_talknet, or a JSON file)",
                              field="calibration")
        if self.perception == "live" and self.model is None:
            # The shipped audio model above Silero VAD: it hears real speech (see
            # assets/mmvap/silero_prob_audio/README.md).
            self.model = str(ASSETS_DIR / "mmvap" / "silero_prob_audio" / "model.pt")
        if self.perception == "precomputed" and self.annotations is None:
            raise ConfigError("perception='precomputed' needs annotations= (a folder written by "
                              "`haru-sim vap annotate`)")
        if not (0 < self.render_width <= 1920 and 0 < self.render_height <= 1080):
            raise ConfigError("render_width/render_height must be within 1920 x 1080")
        return self


def _whole(x: float) -> bool:
    return math.isfinite(x) and round(x) >= 1 and abs(x - round(x)) < 1e-6


def field_names() -> list[str]:
    return configs.field_names(EnvConfig)


def preset_names(envs_dir: Path = ENVS_DIR) -> list[str]:
    return sorted(p.stem for p in Path(envs_dir).glob("*.yaml"))


def preset_path(name: str, envs_dir: Path = ENVS_DIR) -> Path:
    """The YAML file of preset ``name`` (a name in ``envs/`` or a path to a YAML file)."""
    path = Path(name)
    if path.suffix not in (".yaml", ".yml"):
        path = Path(envs_dir) / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown environment preset {name!r}; valid: "
                          f"{', '.join(preset_names(envs_dir))} (or a path to a .yaml file)")
    return path


def read_preset(name: str, envs_dir: Path = ENVS_DIR) -> dict[str, Any]:
    """The mapping stored in preset ``name``, its keys checked (not yet its values)."""
    path = preset_path(name, envs_dir)
    values = configs.read_yaml_mapping(path, "environment parameters")
    configs.check_keys(EnvConfig, values, path, _WHAT)
    return values


def load_config(preset: str = "default", **overrides: Any) -> EnvConfig:
    """Dataclass defaults <- preset ``preset`` <- ``overrides``; every value type-checked
    against its field (``haru_sim.configs.from_mapping``), then range-checked."""
    configs.check_keys(EnvConfig, overrides, OVERRIDES_SOURCE, _WHAT)
    path = preset_path(preset)
    from_preset = configs.from_mapping(EnvConfig, read_preset(preset), source=path, what=_WHAT)
    cfg = configs.from_mapping(EnvConfig, overrides, source=OVERRIDES_SOURCE, base=from_preset,
                               what=_WHAT)
    try:
        return cfg.validate()
    except ConfigError as exc:
        where = path if not overrides else f"{path} with {OVERRIDES_SOURCE}"
        raise ConfigError(f"{where}: {exc}", source=where, field=exc.field) from None


def resolve_path(value: str | Path) -> Path:
    """A relative path from the current folder if it exists there, else from the repo root;
    ``builtin:NAME[/sub]`` is a corpus of the user cache, built on first use
    (:mod:`haru_sim.env.builtin_data`)."""
    if str(value).startswith("builtin:"):
        from haru_sim.env.builtin_data import resolve_builtin

        return resolve_builtin(str(value))
    p = Path(value).expanduser()
    if p.is_absolute() or p.exists():
        return p
    return REPO_ROOT / p
