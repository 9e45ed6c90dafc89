"""Frame-at-a-time MM-VAP inference with bounded memory.

``StreamingMMVAP(model).step(...)`` consumes one model frame (20 ms at 50 Hz) of input and
returns that frame's outputs. It keeps only what the network can still read:

* the STFT's last ``n_fft - hop`` samples and each causal convolution's last ``(k-1)*d`` inputs;
* per attention layer a ring buffer of ``context_frames`` key/value slots, allocated once
  (ALiBi biases are computed from each slot's frame index, so the ring order does not matter);
* the keys/values of the face frames younger than ``face_context_frames``, and the face
  temporal convolutions' last inputs.

Memory is therefore constant over a one-hour stream, and the outputs equal ``MMVAP.forward``
over the same input up to float rounding (the tests check < 1e-4), provided each face frame is
passed at the step at which it becomes available (``face_frames_due``): face frame ``k`` at
25 fps joins at model frame ``2k + 1`` at 50 Hz, the first frame whose end time is at or after
the face frame's end.

An audio encoder without ``init_state``/``step`` (e.g. a ``PretrainedBackbone``) is streamed by
re-running it on a buffer of its last ``receptive_field_frames`` frames of samples; it must
declare that bound, or streaming refuses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import torch
from torch import Tensor

from haru_sim.errors import ConfigError
from haru_sim.vap.model import MMVAP

__all__ = ["FrameOutput", "StreamingMMVAP", "face_frames_due", "stream_offline"]


@dataclass
class FrameOutput:
    """Outputs for one model frame. ``va_probs (2,)`` P(A, B active now); ``vap_probs (256,)``;
    ``p_now (2,)`` and ``p_future (2,)`` (each sums to 1); ``p_silence ()`` P(nobody speaks in
    the next ``SILENCE_BINS`` bins); ``frame`` the model frame index."""

    frame: int
    va_probs: Tensor
    vap_probs: Tensor
    p_now: Tensor
    p_future: Tensor
    p_silence: Tensor


def face_frames_due(frame: int, frame_hz: float, face_fps: float) -> range:
    """Indices of the face frames that become available at model frame ``frame``.

    Face frame ``k`` is available from ``t = ceil((k+1) * hz / fps) - 1``, so ``t >= frame``
    iff ``k >= floor(frame * fps / hz)`` (exact rational arithmetic, as in
    ``face_available_frame``).
    """
    ratio = Fraction(face_fps).limit_denominator(10**6) / Fraction(frame_hz).limit_denominator(10**6)
    return range(math.floor(frame * ratio), math.floor((frame + 1) * ratio))


class StreamingMMVAP:
    """Run an ``MMVAP`` one frame at a time (batch of one dialogue; speaker A = row 0).

    The model is put in eval mode. Call ``reset()`` between dialogues.
    """

    def __init__(self, model: MMVAP):
        self.model = model.eval()
        self.config = model.config
        enc = model.audio_encoder
        self._audio_native = enc is not None and hasattr(enc, "step")
        if enc is not None and not self._audio_native:
            rf = getattr(enc, "receptive_field_frames", None)
            if rf is None:
                raise ConfigError("the audio encoder has no step() and no finite "
                                  "receptive_field_frames: it cannot be streamed exactly")
            self._audio_buffer_samples = int(rf) * self.config.hop
        self.reset()

    # ---- state ----
    def reset(self) -> None:
        m = self.model
        self.frame = 0
        self._audio_state: Any = None
        if m.audio_encoder is not None:
            self._audio_state = (m.audio_encoder.init_state(2) if self._audio_native
                                 else torch.zeros(2, 0))
        self._va_state = m.va_encoder.init_state(2) if m.va_encoder is not None else None
        self._face_cache = m.face_fusion.init_cache() if m.face_fusion is not None else None
        self._face_conv_state = (m.face_temporal.init_state(2) if m.face_temporal is not None
                                 else None)
        # a face encoder with temporal state (a pretrained backbone on past-only windows)
        self._face_enc_state = (m.face_encoder.init_state(2)
                                if hasattr(m.face_encoder, "step") else None)
        self._speaker_caches = [b.init_cache() for b in m.speaker_blocks]
        self._cross_caches = [b.init_cache() for b in m.cross_blocks]

    def cache_lengths(self) -> dict[str, int]:
        """Frames held: ``kv`` the most filled key/value ring buffer, ``kv_capacity`` its size
        (``context_frames``, allocated once), ``face`` face frames cached, ``audio_samples`` the
        re-computation buffer of an encoder without ``step``."""
        attn = [c for c in self._speaker_caches]
        attn += [c[s] for c in self._cross_caches for s in ("self", "cross")]
        kv = [int((c["times"] >= 0).sum()) for c in attn if c["times"] is not None]
        capacity = [c["k"].shape[2] for c in attn if c["k"] is not None]
        face = 0
        if self._face_cache is not None and self._face_cache["k"] is not None:
            face = self._face_cache["k"].shape[2]
        audio = 0
        if self._audio_state is not None and not self._audio_native:
            audio = self._audio_state.shape[-1]
        return {"kv": max(kv, default=0), "kv_capacity": max(capacity, default=0),
                "face": face, "audio_samples": audio}

    def state_bytes(self) -> int:
        """Bytes of tensors held as streaming state (caches, buffers)."""
        def size(obj: Any) -> int:
            if isinstance(obj, Tensor):
                return obj.numel() * obj.element_size()
            if isinstance(obj, dict):
                return sum(size(v) for v in obj.values())
            if isinstance(obj, (list, tuple)):
                return sum(size(v) for v in obj)
            return 0

        return size([self._audio_state, self._va_state, self._face_cache, self._face_conv_state,
                     self._speaker_caches, self._cross_caches])

    # ---- one frame ----
    @torch.no_grad()
    def step(self, audio_hop: Tensor | None = None, va_frame: Tensor | None = None,
             face: Tensor | None = None, face_present: Tensor | None = None,
             audio_present: Tensor | None = None, word_ids: Tensor | None = None,
             word_feats: Tensor | None = None) -> FrameOutput:
        """Advance by one model frame.

        ``audio_hop (2, hop)``: this frame's samples of A and B. ``va_frame (2,)``: voice
        activity in this frame (read only by variants with ``use_va``). ``face``: None when no
        new face frame arrives at this step, else ``(2, H, W)`` (or ``(2, H, W, 3)`` RGB, or
        ``(2, F)`` features), or
        ``(n, 2, ...)`` for several; ``face_present (2,)`` / ``(n, 2)`` bool, False = no face
        (its pixels are never read). ``audio_present (2,)`` bool, False = audio missing.
        ``word_ids (2, WORD_HISTORY)`` / ``word_feats (2, WORD_FEATURES)``: this frame's row of
        ``haru_sim.vap.words.word_inputs`` (variants with ``use_words`` only; the lexical branch
        is per frame, so it needs no state here).
        """
        m, c = self.model, self.config
        parts = []
        if m.audio_encoder is not None:
            if audio_hop is None:
                raise ValueError("this MM-VAP variant reads audio: pass audio_hop (2, hop)")
            hop = torch.as_tensor(audio_hop, dtype=torch.float32).reshape(2, c.hop)
            a = self._audio_step(hop, face, face_present)
            if audio_present is not None:
                a = torch.where(torch.as_tensor(audio_present).bool().view(2, 1), a,
                                m.missing_audio)
            parts.append(a)
        if m.va_encoder is not None:
            if va_frame is None:
                raise ValueError("this MM-VAP variant reads voice activity: pass va_frame (2,)")
            v, self._va_state = m.va_encoder.step(
                torch.as_tensor(va_frame, dtype=torch.float32).reshape(2), self._va_state)
            parts.append(v)
        if m.word_encoder is not None:
            if word_ids is None or word_feats is None:
                raise ValueError("this MM-VAP variant reads words: pass word_ids and word_feats")
            parts.append(m.word_encoder(torch.as_tensor(word_ids).reshape(2, -1),
                                        torch.as_tensor(word_feats).reshape(2, -1)))
        x = sum(parts[1:], parts[0])

        if m.face_fusion is not None:
            if face is not None:
                self._push_faces(face, face_present)
            x = m.face_fusion.step(x, self.frame, self._face_cache)
        for block, cache in zip(m.speaker_blocks, self._speaker_caches, strict=True):
            x = block.step(x, cache)
        for block, cache in zip(m.cross_blocks, self._cross_caches, strict=True):
            x = block.step(x, cache)
        out = m.output_heads(x.unsqueeze(1))
        self.frame += 1
        return self._frame_output(out.va_logits[0, 0], out.vap_logits[0, 0])

    def _audio_step(self, hop: Tensor, face: Tensor | None = None,
                    face_present: Tensor | None = None) -> Tensor:
        enc = self.model.audio_encoder
        if self._audio_native and getattr(enc, "reads_faces", False):  # audio-visual backbone
            from haru_sim.vap.backbones.adapted import streamed_face_rows

            a, self._audio_state = enc.step(hop, self._audio_state,
                                            streamed_face_rows(face, face_present,
                                                               self.config.face_branch))
            return a
        if self._audio_native:
            a, self._audio_state = enc.step(hop, self._audio_state)
            return a
        # Bounded re-computation for encoders without a step(): exact once the buffer holds the
        # encoder's whole receptive field; before that it holds the stream from its start.
        buf = torch.cat([self._audio_state, hop], dim=-1)[:, -self._audio_buffer_samples:]
        self._audio_state = buf
        return enc(buf)[:, -1]

    def _push_faces(self, face: Tensor, present: Tensor | None) -> None:
        m = self.model
        face = torch.as_tensor(face)
        if self.config.face_branch == "features":
            frame_dims = 1
        else:  # (H, W) grayscale, or (H, W, 3) RGB channels last
            frame_dims = 3 if face.dim() in (4, 5) and face.shape[-1] == 3 else 2
        if face.dim() == 1 + frame_dims:
            face = face.unsqueeze(0)
        n = face.shape[0]
        if present is None:
            present = torch.ones(n, 2, dtype=torch.bool)
        present = torch.as_tensor(present).bool().reshape(n, 2)
        for i in range(n):
            # (1, 2, 1, ...): one dialogue, two speakers, one face frame each
            if self._face_enc_state is not None:
                from haru_sim.vap.backbones.adapted import face_encoder_step

                emb, pres, self._face_enc_state = face_encoder_step(
                    m.face_encoder, face[i], present[i], self._face_enc_state)
            else:
                emb, pres = m.encode_faces(face[i].unsqueeze(0).unsqueeze(2),
                                           present[i].view(1, 2, 1))
                emb = emb[:, 0]
            if m.face_temporal is not None:
                emb, self._face_conv_state = m.face_temporal.step(emb, self._face_conv_state)
            m.face_fusion.push_face(emb, pres[:, 0], self.frame, self._face_cache)

    def _frame_output(self, va_logits: Tensor, vap_logits: Tensor) -> FrameOutput:
        from haru_sim.vap.probabilities import p_future, p_now, p_silence

        probs = vap_logits.softmax(-1)
        return FrameOutput(frame=self.frame - 1, va_probs=va_logits.sigmoid(), vap_probs=probs,
                           p_now=p_now(probs), p_future=p_future(probs),
                           p_silence=p_silence(probs))


def stream_offline(streamer: StreamingMMVAP, audio: Tensor | None = None,
                   va: Tensor | None = None, faces: Tensor | None = None,
                   face_mask: Tensor | None = None, n_frames: int | None = None,
                   word_ids: Tensor | None = None,
                   word_feats: Tensor | None = None) -> list[FrameOutput]:
    """Feed one dialogue's offline arrays through ``streamer`` frame by frame.

    ``audio (2, n_samples)``, ``va (T, 2)``, ``faces (2, K, ...)``, ``face_mask (2, K)``; face
    frames are pushed at the step they become available (``face_frames_due``), exactly what a
    live capture loop should do. Returns one ``FrameOutput`` per frame.
    """
    c = streamer.config
    if n_frames is None:
        n_frames = va.shape[0] if va is not None else audio.shape[-1] // c.hop
    outputs = []
    for t in range(n_frames):
        hop = None if audio is None else audio[:, t * c.hop:(t + 1) * c.hop]
        v = None if va is None else va[t]
        face = present = None
        if faces is not None:
            due = [k for k in face_frames_due(t, c.frame_hz, c.face_fps) if k < faces.shape[1]]
            if due:
                face = faces[:, due].transpose(0, 1)
                present = (None if face_mask is None else face_mask[:, due].transpose(0, 1))
        words = ({} if word_ids is None else
                 {"word_ids": word_ids[t], "word_feats": word_feats[t]})
        outputs.append(streamer.step(hop, v, face, present, **words))
    return outputs
