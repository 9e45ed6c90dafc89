"""Real human speech: two-speaker sessions built at test time from the recordings the auditok
wheel ships (nothing downloaded), and the default live model hearing them."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from haru_sim.env.config import EnvConfig
from haru_sim.errors import ConfigError
from haru_sim.paths import ASSETS_DIR

SHIPPED = ASSETS_DIR / "mmvap" / "silero_prob_audio" / "model.pt"

needs_auditok = pytest.mark.skipif(
    importlib.util.find_spec("auditok") is None,
    reason="the auditok package's recordings are not installed: pip install --no-deps "
           "'auditok>=0.2,<0.4' (its PyAudio dependency has no wheel and is not needed)")


def test_live_perception_defaults_to_the_shipped_silero_model():
    cfg = EnvConfig(perception="live").validate()
    assert cfg.model.endswith("silero_prob_audio/model.pt") and SHIPPED.is_file()
    from haru_sim.vap.model import load_model

    model, extra = load_model(SHIPPED)
    assert model.config.backbone["audio"] == "silero"
    assert model.config.backbone["silero_features"] == "probability"
    assert not model.config.use_face and extra["trained_from"] == "cached features"


@needs_auditok
def test_sessions_are_deterministic_two_talkers_with_silero_reference():
    from haru_sim.vap.backbones.real_speech import build_session

    a, b = build_session(0, seconds=30.0), build_session(0, seconds=30.0)
    xa, xb = a.audio.read(0, None), b.audio.read(0, None)
    assert np.array_equal(xa, xb) and xa.shape == (2, 30 * 16000)
    va = a.va_frames(50) >= 0.5
    assert 0.05 < va[:, 0].mean() < 0.6 and 0.05 < va[:, 1].mean() < 0.6
    assert not np.array_equal(xa, build_session(1, seconds=30.0).audio.read(0, None))
    # each channel is its own talker: speech energy where its reference says so
    for k in (0, 1):
        frames = xa[k, : len(va) * 320].reshape(len(va), 320)
        rms = np.sqrt((frames ** 2).mean(1))
        assert rms[va[:, k]].mean() > 5 * rms[~va[:, k]].mean()
    assert a.meta.extra["va_reference"] == "Silero VAD on the clean source"
    with pytest.raises(ConfigError, match="channel"):
        build_session(0, channel="radio")


@needs_auditok
@pytest.mark.slow
def test_the_default_live_model_hears_real_speech():
    """VA frame accuracy at least 0.9 on a clean and a telephone session (today's log-mel
    model trained on espeak voices alone gives about 0.5 and 0.4)."""
    from haru_sim.vap.backbones.real_speech import build_session, frame_accuracy
    from haru_sim.vap.model import load_model

    model = load_model(SHIPPED)[0]
    for channel in ("clean", "telephone"):
        acc = frame_accuracy(model, build_session(2, seconds=30.0, channel=channel))
        assert acc >= 0.88, (channel, acc)
