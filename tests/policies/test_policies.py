"""Scripted policies on hand-made observation dicts (no environment needed)."""

from __future__ import annotations

import numpy as np
import pytest

from haru_sim.errors import ConfigError
from haru_sim.mediation.contract import OBS_BLOCKS, OBS_SIZE, SPEAKERS, flat_slice
from haru_sim.policies import (
    GAZE_GROUP,
    MediatorPolicy,
    ReactivePolicy,
    as_obs_dict,
    load_agent,
    make_policy,
    preset_names,
)
from haru_sim.policies.mediator import MediatorConfig, thresholds
from haru_sim.policies.reactive import ReactiveConfig

DT = 0.05


def obs(va=(0.0, 0.0), p_now=(0.5, 0.5), p_future=(0.5, 0.5), p_bc=(0.0, 0.0),
        share=(0.5, 0.5), silence=0.0, robot_speaking=0.0, faces=(1.0, 1.0),
        snr_db=(60.0, 60.0), latency=0.0, gaze_on=(0.0, 0.0),
        p_silence=None) -> dict[str, np.ndarray]:
    """One observation by column name; ``p_silence`` defaults to 1 when nobody is voice-active
    (a silent prediction) and 0 otherwise."""
    if p_silence is None:
        p_silence = float(max(va) < 0.5)
    values = {"current_mutual_silence_s": silence, "overlaps_per_min": 0.0, "p_silence": p_silence,
              "seconds_since_last_intervention": 60.0, "robot_speaking": robot_speaking,
              "perception_latency_s": latency, "gaze_target_group": 1.0}
    for s, who in enumerate(SPEAKERS):
        values |= {f"va_prob_{who}": va[s], f"p_now_{who}": p_now[s], f"p_future_{who}": p_future[s],
                   f"p_bc_{who}": p_bc[s], f"speaking_share_{who}": share[s],
                   f"floor_acquisitions_per_min_{who}": 2.0, f"face_visible_{who}": faces[s],
                   f"audio_snr_{who}_db_60": snr_db[s] / 60, f"gaze_on_{who}": gaze_on[s]}
    return {name: np.array([values.get(c, 0.0) for c in block.columns], np.float32)
            for name, block in OBS_BLOCKS.items()}


def run(policy, frames, t0=0.0):
    """Feed (obs, steps) pairs at 20 Hz; return every action."""
    out, t = [], t0
    for o, steps in frames:
        for _ in range(steps):
            out.append(policy.act(o, {"time": t}))
            t += DT
    return np.array(out)


# --- observation layout ---------------------------------------------------------------------

def test_flat_box_splits_like_the_dict():
    o = obs(va=(0.9, 0.1), silence=1.5)
    flat = np.zeros(OBS_SIZE, np.float32)
    for k in o:
        flat[flat_slice(k)] = o[k]
    d = as_obs_dict(flat)
    for k in o:
        np.testing.assert_allclose(d[k], o[k])
    with pytest.raises(ConfigError):
        as_obs_dict(flat[:-1])


# --- reactive -------------------------------------------------------------------------------

def test_reactive_gazes_at_speaker_only_after_hangover():
    p = ReactivePolicy(ReactiveConfig(hangover_s=0.3))
    p.reset(0)
    a = run(p, [(obs(va=(0.9, 0.1)), 10)])
    # Steps at 0.00 .. 0.25 s: not yet; at 0.30 s the hangover is reached.
    assert (a[:6, 0] == GAZE_GROUP).all()
    assert (a[6:, 0] == 0).all()
    # B now speaks alone: the gaze stays on A until B has spoken for the hangover.
    b = run(p, [(obs(va=(0.1, 0.9)), 10)], t0=0.5)
    assert (b[:6, 0] == 0).all() and (b[6:, 0] == 1).all()
    # Silence: the gaze stays on the last speaker (carry-over).
    c = run(p, [(obs(silence=0.5), 5)], t0=1.0)
    assert (c[:, 0] == 1).all()


def test_reactive_intervenes_only_after_threshold_once_per_silence():
    p = ReactivePolicy(ReactiveConfig(silence_threshold_s=2.0, min_seconds_between_interventions=0.0))
    p.reset(0)
    run(p, [(obs(va=(0.9, 0.1), share=(0.8, 0.2)), 10)])
    acts = []
    t = 0.5
    for k in range(60):  # 3 s of mutual silence
        acts.append(p.act(obs(silence=k * DT, share=(0.8, 0.2)), {"time": t}))
        t += DT
    acts = np.array(acts)
    fired = np.flatnonzero(acts[:, 1] > 0)
    assert list(fired) == [40]  # silence 2.0 s exactly, once
    assert acts[40, 1] == 2  # the less talkative person is B
    # A shorter silence (1.9 s) never triggers.
    p.reset(0)
    run(p, [(obs(va=(0.9, 0.1)), 10)])
    short = run(p, [(obs(silence=1.9), 20)], t0=0.5)
    assert (short[:, 1] == 0).all()


def test_reactive_respects_spacing_and_robot_speaking():
    p = ReactivePolicy(ReactiveConfig(silence_threshold_s=1.0, min_seconds_between_interventions=10.0))
    p.reset(0)
    run(p, [(obs(va=(0.9, 0.1)), 5)])
    assert p.act(obs(silence=1.0), {"time": 1.0})[1] > 0
    # Speech, then another long silence 3 s later: too soon.
    p.act(obs(va=(0.9, 0.1)), {"time": 2.0})
    assert p.act(obs(silence=1.5), {"time": 4.0})[1] == 0
    # Much later, but the robot is speaking.
    p.act(obs(va=(0.9, 0.1)), {"time": 20.0})
    assert p.act(obs(silence=1.5, robot_speaking=1.0), {"time": 22.0})[1] == 0
    assert p.act(obs(silence=1.55), {"time": 22.05})[1] > 0


def test_reactive_no_intervention_before_anyone_spoke():
    p = ReactivePolicy()
    p.reset(0)
    a = run(p, [(obs(silence=5.0), 20)])
    assert (a[:, 1] == 0).all()


def test_reactive_keeps_time_without_info_time():
    p = ReactivePolicy(ReactiveConfig(hangover_s=0.1, dt_s=0.05))
    p.reset()
    acts = [p.act(obs(va=(0.1, 0.9)), {}) for _ in range(4)]
    assert [a[0] for a in acts] == [GAZE_GROUP, GAZE_GROUP, 1, 1]


# --- mediator -------------------------------------------------------------------------------

def _speaking_a(p: MediatorPolicy, steps: int = 10, t0: float = 0.0) -> float:
    run(p, [(obs(va=(0.9, 0.1), p_now=(0.9, 0.1), p_future=(0.8, 0.2)), steps)], t0=t0)
    return t0 + steps * DT


def test_mediator_moves_gaze_to_predicted_speaker_before_voice_activity_changes():
    p = MediatorPolicy()
    p.reset(0)
    t = _speaking_a(p)
    assert p.holder == 0 and p.gaze == 0
    # A still speaks (va unchanged), but p_future says B will take the floor.
    a = run(p, [(obs(va=(0.9, 0.1), p_now=(0.7, 0.3), p_future=(0.2, 0.8)), 6)], t0=t)
    # Confirmed after shift_confirm_s (0.1 s): step 3 of 6 and later.
    assert a[0, 0] == 0 and a[1, 0] == 0
    assert (a[2:, 0] == 1).all()
    assert p.holder == 0  # the floor itself has not moved: only the gaze is prepared


def test_mediator_shift_from_p_now_in_a_silence():
    p = MediatorPolicy()
    p.reset(0)
    t = _speaking_a(p)
    a = run(p, [(obs(silence=0.1, p_now=(0.2, 0.8), p_future=(0.5, 0.5)), 4)], t0=t)
    assert a[-1, 0] == 1
    # While A still speaks, p_now alone (A's own continuation) does not move the gaze.
    p.reset(0)
    t = _speaking_a(p)
    a = run(p, [(obs(va=(0.9, 0.1), p_now=(0.2, 0.8), p_future=(0.6, 0.4)), 4)], t0=t)
    assert (a[:, 0] == 0).all()


def test_mediator_undoes_a_prepared_shift_when_it_was_a_hold():
    p = MediatorPolicy()
    p.reset(0)
    t = _speaking_a(p)
    run(p, [(obs(va=(0.9, 0.1), p_future=(0.2, 0.8)), 4)], t0=t)
    assert p.gaze == 1
    a = run(p, [(obs(va=(0.9, 0.1), p_future=(0.7, 0.3)), 2)], t0=t + 0.2)
    assert (a[:, 0] == 0).all()


def test_mediator_holds_gaze_without_prediction():
    p = MediatorPolicy()
    p.reset(0)
    t = _speaking_a(p)
    a = run(p, [(obs(va=(0.9, 0.1), p_future=(0.6, 0.4)), 20)], t0=t)
    assert (a[:, 0] == 0).all()


def test_mediator_overlap_goes_to_the_one_taking_the_floor():
    p = MediatorPolicy()
    p.reset(0)
    t = _speaking_a(p)
    a = run(p, [(obs(va=(0.9, 0.9), p_future=(0.3, 0.7)), 1)], t0=t)
    assert a[0, 0] == 1
    # Overlap where B is not predicted to take over: keep A.
    p.reset(0)
    t = _speaking_a(p)
    a = run(p, [(obs(va=(0.9, 0.9), p_future=(0.7, 0.3)), 10)], t0=t)
    assert (a[:, 0] == 0).all() and p.holder == 0


def test_mediator_backchannel_keeps_floor_and_suppresses_intervention():
    cfg = MediatorConfig(silence_s=0.5, dominance_silence_s=0.5, orient_lead_s=0.0)
    p = MediatorPolicy(cfg)
    p.reset(0)
    t = _speaking_a(p)
    # A pause in which B's backchannel is predicted: a long enough, quiet-looking silence, but
    # no prompt and no gaze change.
    a = run(p, [(obs(silence=0.6 + k * DT, p_bc=(0.0, 0.8), share=(0.8, 0.2)), 1) for k in range(10)], t0=t)
    assert (a[:, 1] == 0).all()
    assert (a[:, 0] == 0).all()
    # The backchannel itself (B briefly active while announced by p_bc) does not take the floor.
    run(p, [(obs(va=(0.1, 0.9), p_bc=(0.0, 0.8), p_future=(0.5, 0.5)), 8)], t0=t + 0.5)
    assert p.holder == 0 and p.gaze == 0
    # The same silence without the BC prediction triggers a prompt to B.
    p.reset(0)
    t = _speaking_a(p)
    a = run(p, [(obs(silence=0.6 + k * DT, share=(0.8, 0.2)), 1) for k in range(10)], t0=t)
    assert a[0, 1] == 2


def test_mediator_orients_then_prompts_the_less_talkative_person():
    cfg = MediatorConfig(silence_s=1.2, orient_lead_s=0.3, dominance_share=0.9)
    p = MediatorPolicy(cfg)
    p.reset(0)
    t = _speaking_a(p)
    acts = run(p, [(obs(silence=k * DT, share=(0.6, 0.4)), 1) for k in range(25)], t0=t)
    first_orient = np.flatnonzero(acts[:, 0] == 1)[0]
    first_prompt = np.flatnonzero(acts[:, 1] > 0)[0]
    assert first_orient == 18  # silence 0.9 s = 1.2 - 0.3
    assert first_prompt == 24 and acts[first_prompt, 1] == 2
    # While the robot speaks the gaze stays on the addressee, and there is no second prompt.
    during = run(p, [(obs(silence=1.25 + k * DT, robot_speaking=1.0), 1) for k in range(20)],
                 t0=t + 1.25)
    assert (during[:, 0] == 1).all() and (during[:, 1] == 0).all()
    # The prompt over and the silence still going on: back to the floor holder, no new prompt.
    after = run(p, [(obs(silence=2.3 + k * DT), 1) for k in range(5)], t0=t + 2.3)
    assert (after[:, 0] == 0).all() and (after[:, 1] == 0).all()


def test_mediator_no_prompt_when_someone_is_predicted_to_speak():
    p = MediatorPolicy()
    p.reset(0)
    t = _speaking_a(p)
    a = run(p, [(obs(silence=k * DT, p_now=(0.3, 0.7), p_future=(0.1, 0.9)), 1) for k in range(60)], t0=t)
    assert (a[:, 1] == 0).all()


def test_mediator_fallback_prompts_after_long_silence_whatever_the_prediction():
    cfg = MediatorConfig(fallback_silence_s=2.0, orient_lead_s=0.0)
    p = MediatorPolicy(cfg)
    p.reset(0)
    t = _speaking_a(p)
    a = run(p, [(obs(silence=k * DT, p_now=(0.85, 0.15)), 1) for k in range(60)], t0=t)
    assert list(np.flatnonzero(a[:, 1] > 0)) == [40]
    # A confident prediction (above fallback_max_p) still blocks it.
    p.reset(0)
    t = _speaking_a(p)
    a = run(p, [(obs(silence=k * DT, p_now=(0.95, 0.05)), 1) for k in range(60)], t0=t)
    assert (a[:, 1] == 0).all()


def test_quiet_bounds_for_p_now_and_p_future():
    # p_future 0.8: the MM-VAP mediator (quiet_max_p_future 0.9) still prompts, the oracle
    # (0.6: a true future is exact) does not; p_now 0.7 blocks both.
    def prompts(name, **vap):
        p = make_policy(name)
        p.reset(0)
        t = _speaking_a(p)
        a = run(p, [(obs(silence=k * DT, **vap), 1) for k in range(40)], t0=t)
        return bool((a[:, 1] > 0).any())

    assert prompts("mmvap", p_future=(0.8, 0.2)) and not prompts("oracle", p_future=(0.8, 0.2))
    assert not prompts("mmvap", p_now=(0.7, 0.3)) and not prompts("oracle", p_now=(0.7, 0.3))
    assert prompts("mmvap") and prompts("oracle")


def test_mediator_silence_rule_reads_p_silence():
    # p_now / p_future at 0.5 / 0.5 say "nobody" as much as "both": p_silence decides.
    def first_prompt(p_silence, **cfg):
        p = MediatorPolicy(MediatorConfig(orient_lead_s=0.0, **cfg))
        p.reset(0)
        t = _speaking_a(p)
        a = run(p, [(obs(silence=k * DT, p_silence=p_silence), 1) for k in range(60)], t0=t)
        hits = np.flatnonzero(a[:, 1] > 0)
        return int(hits[0]) if len(hits) else None

    assert MediatorConfig().quiet_min_p_silence == 0.5  # agents/mmvap.yaml's default too
    assert first_prompt(0.5) == 24 and first_prompt(0.9) == 24  # silence_s 1.2 s
    assert first_prompt(0.45) is None  # someone is more likely than not to speak within 1.2 s
    assert first_prompt(0.45, quiet_min_p_silence=0.4) == 24
    # The ablation ignores it, as it ignores the other predictions.
    assert first_prompt(0.0, blank_predictions=True) == 24
    assert make_policy("mmvap").config.quiet_min_p_silence == 0.5


def test_degraded_input_raises_the_p_silence_bound():
    cfg = MediatorConfig(quiet_min_p_silence=0.9, threshold_margin=0.15)
    assert thresholds(cfg, 0.0).quiet_min_p_silence == pytest.approx(0.9)
    assert thresholds(cfg, 0.5).quiet_min_p_silence == pytest.approx(0.975)
    assert thresholds(cfg, 1.0).quiet_min_p_silence == 1.0  # never above 1
    with pytest.raises(ConfigError, match="quiet_min_p_silence"):
        MediatorConfig(quiet_min_p_silence=1.5)


def test_mediator_dominance_prompts_sooner():
    cfg = MediatorConfig(silence_s=1.2, dominance_silence_s=0.6, orient_lead_s=0.0)
    first = {}
    for share in ((0.5, 0.5), (0.85, 0.15)):
        p = MediatorPolicy(cfg)
        p.reset(0)
        t = _speaking_a(p)
        a = run(p, [(obs(silence=k * DT, share=share), 1) for k in range(40)], t0=t)
        first[share] = int(np.flatnonzero(a[:, 1] > 0)[0]) * DT
    assert first[(0.85, 0.15)] == pytest.approx(0.6)
    assert first[(0.5, 0.5)] == pytest.approx(1.2)


def test_mediator_group_gaze_before_anyone_holds_the_floor():
    p = MediatorPolicy()
    p.reset(0)
    a = run(p, [(obs(silence=1.0), 5)])
    assert (a[:, 0] == GAZE_GROUP).all()


@pytest.mark.parametrize("degraded", [
    {"snr_db": (2.0, 2.0)},
    {"latency": 0.5},
    {"faces": (0.0, 0.0)},
])
def test_mediator_is_conservative_with_degraded_input(degraded):
    cfg = MediatorConfig()
    clean, bad = MediatorPolicy(cfg), MediatorPolicy(cfg)
    clean.reset(0)
    bad.reset(0)
    pf = (0.25, 0.75)  # above the clean shift threshold (0.7), below a degraded one
    for p, extra in ((clean, {}), (bad, degraded)):
        run(p, [(obs(va=(0.9, 0.1), **extra), 10)])
        run(p, [(obs(va=(0.9, 0.1), p_future=pf, **extra), 6)], t0=0.5)
    assert clean.gaze == 1
    th = bad.last
    assert th.degradation > 0
    assert th.shift > cfg.shift_threshold and th.silence_s > cfg.silence_s
    if th.degradation >= 0.7:
        assert bad.gaze == 0
    # Degraded input delays the prompt.
    when = {}
    for name, extra in (("clean", {}), ("bad", degraded)):
        p = MediatorPolicy(cfg)
        p.reset(0)
        t = _speaking_a(p)
        a = run(p, [(obs(silence=k * DT, **extra), 1) for k in range(80)], t0=t)
        hits = np.flatnonzero(a[:, 1] > 0)
        when[name] = hits[0] if len(hits) else 10**6
    assert when["bad"] > when["clean"]


def test_mediator_face_of_unwatched_person_is_not_degradation():
    p = MediatorPolicy(MediatorConfig(degradation_tau_s=0.0))  # no smoothing
    p.reset(0)
    p.act(obs(faces=(1.0, 0.0), gaze_on=(1.0, 0.0)), {"time": 0.0})
    assert p.last.degradation == 0.0
    p.act(obs(faces=(0.0, 1.0), gaze_on=(1.0, 0.0)), {"time": 0.05})
    assert p.last.degradation == pytest.approx(0.5)  # face_weight x the watched face missing
    p.act(obs(faces=(0.0, 1.0), gaze_on=(0.0, 0.0)), {"time": 0.1})
    assert p.last.degradation == 0.0  # in transit: one face in view is enough


def test_mediator_zero_snr_is_no_audio_not_noise():
    p = MediatorPolicy()
    p.reset(0)
    p.act(obs(snr_db=(0.0, 0.0)), {"time": 0.0})
    assert p.last.degradation == 0.0
    p.reset(0)
    p.act(obs(snr_db=(-6.0, -6.0)), {"time": 0.0})
    assert p.last.degradation == 1.0


def test_mediator_smooths_flickering_face_dropout():
    p = MediatorPolicy()
    p.reset(0)
    ds = []
    for k in range(100):
        dropped = k % 3 == 0  # one frame in three
        p.act(obs(faces=(0.0 if dropped else 1.0, 1.0), gaze_on=(1.0, 0.0)), {"time": k * DT})
        ds.append(p.last.degradation)
    late = np.array(ds[60:])
    assert late.max() - late.min() < 0.1 and 0.1 < late.mean() < 0.25  # about 0.5 / 3


# --- random, presets, errors ----------------------------------------------------------------

def test_random_policy_is_seeded():
    def actions(seed):
        p = make_policy("random", p_intervene=0.2)
        p.reset(seed)
        return np.array([p.act(obs(), {}) for _ in range(200)])

    a, b, c = actions(3), actions(3), actions(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert set(a[:, 0]) <= {0, 1, 2} and set(a[:, 1]) <= {0, 1, 2} and (a[:, 1] > 0).any()


def test_presets_load():
    names = preset_names()
    assert {"reactive", "mmvap", "oracle", "random"} <= set(names)
    from haru_sim.mediation.scoring import GroundTruth

    # The ceiling reads the episode's ground truth from the reset info; the others ignore it.
    info = {"time": 0.0, "truth": GroundTruth(np.zeros((40, 2)), 20.0)}
    for n in names:
        p = make_policy(n)
        p.reset(0)
        act = p.act(obs(), info)
        assert act.shape == (2,) and act.dtype.kind == "i"
    assert load_agent("oracle").env == {"perception": "oracle"}
    assert type(make_policy("mmvap").config) is MediatorConfig
    assert make_policy("reactive", silence_threshold_s=1.0).config.silence_threshold_s == 1.0


def test_unknown_parameter_and_agent_raise_config_error():
    with pytest.raises(ConfigError, match="valid:.*silence_threshold_s"):
        make_policy("reactive", silence_treshold_s=1.0)
    with pytest.raises(ConfigError, match="mmvap"):
        make_policy("no_such_agent")
    with pytest.raises(ConfigError, match="must be"):
        make_policy("mmvap", shift_threshold=1.5)


def test_preset_file_with_unknown_parameter(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("policy: mmvap\nparams:\n  shift_treshold: 0.7\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml.*shift_threshold"):
        make_policy(bad)
    good = tmp_path / "mine.yaml"
    good.write_text("policy: reactive\nparams:\n  hangover_s: 0.1\n")
    p = make_policy(good)
    assert p.name == "mine" and p.config.hangover_s == 0.1


def test_preset_values_are_type_checked(tmp_path):
    bad = tmp_path / "typed.yaml"
    bad.write_text("policy: reactive\nparams:\n  hangover_s: abc\n")
    with pytest.raises(ConfigError, match=r"typed\.yaml: hangover_s: expected a number, got 'abc'"):
        make_policy(bad)
    with pytest.raises(ConfigError, match="hangover_s: expected a number, got True"):
        make_policy("reactive", hangover_s=True)
    bad.write_text("policy: 3\n")
    with pytest.raises(ConfigError, match="unknown policy 3"):
        load_agent(bad)


# --- the registry ---------------------------------------------------------------------------

def test_registry_lookup():
    from haru_sim.policies import LearnedPolicy, OracleConfig, policy_entry, policy_names

    assert policy_names() == ["ceiling", "last_speaker", "mmvap", "oracle", "random", "reactive",
                              "rl"]
    entry = policy_entry("oracle")
    assert entry.name == "oracle" and entry.config_cls is OracleConfig
    assert policy_entry("rl").cls is LearnedPolicy
    with pytest.raises(ConfigError, match="unknown policy 'nope'; registered: ceiling, last_speaker, mmvap, oracle"):
        policy_entry("nope")


def test_policy_modules_do_not_import_the_package():
    """Registration lives in policies/__init__: base imports no policy module and no policy
    module imports the package (that was an import loop)."""
    import ast
    from pathlib import Path

    import haru_sim.policies as pkg

    folder = Path(pkg.__file__).parent
    for f in folder.glob("*.py"):
        if f.name == "__init__.py":
            continue
        imported = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module)
            elif isinstance(node, ast.Import):
                imported.update(a.name for a in node.names)
        assert "haru_sim.policies" not in imported, f.name
        if f.name == "base.py":
            assert not {m for m in imported if m.startswith("haru_sim.policies.")}, imported
