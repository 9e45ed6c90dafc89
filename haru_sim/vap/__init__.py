"""MM-VAP: projection codebook, turn-taking events, zero-shot scores and metrics, the model."""

# Projection objective, labels, events, zero-shot scores and metrics.
from haru_sim.vap.codebook import (
    IGNORE_INDEX,
    DialogState,
    LabelChunk,
    ProjectionCodebook,
    chunk_labels,
    decode_states,
    encode_states,
    iter_chunks,
    labels_from_va,
)
from haru_sim.vap.events import (
    EVENT_NAMES,
    EventConfig,
    EventRegion,
    Events,
    dialog_states,
    extract_events,
    fill_pauses,
)
from haru_sim.vap.metrics import (
    EventResult,
    EventTable,
    balanced_accuracy,
    evaluate,
    evaluate_events,
    tune_threshold,
    weighted_f1,
)
from haru_sim.vap.probabilities import (
    bin_activity,
    dialog_state_probs,
    p_future,
    p_now,
    p_silence,
    semantic_loss,
)
from haru_sim.vap.zero_shot import (
    EVENT_SCORE,
    EventScores,
    concat_scores,
    frame_scores,
    p_bc,
    zero_shot_scores,
)

__all__ = [
    "EVENT_NAMES",
    "EVENT_SCORE",
    "IGNORE_INDEX",
    "DialogState",
    "EventConfig",
    "EventRegion",
    "EventResult",
    "EventScores",
    "EventTable",
    "Events",
    "LabelChunk",
    "ProjectionCodebook",
    "balanced_accuracy",
    "bin_activity",
    "chunk_labels",
    "concat_scores",
    "decode_states",
    "dialog_state_probs",
    "dialog_states",
    "encode_states",
    "evaluate",
    "evaluate_events",
    "extract_events",
    "fill_pauses",
    "frame_scores",
    "iter_chunks",
    "labels_from_va",
    "p_bc",
    "p_future",
    "p_now",
    "p_silence",
    "semantic_loss",
    "tune_threshold",
    "weighted_f1",
    "zero_shot_scores",
]

# The network, its loss, training augmentation, backbones with LoRA, streaming inference.
from haru_sim.vap.augment import MMVAPBatch, augment, modality_dropout, swap_speakers  # noqa: E402
from haru_sim.vap.backbone import (  # noqa: E402
    AudioEncoder,
    FaceEncoder,
    LoraSettings,
    PretrainedBackbone,
    apply_lora,
    assert_new_layers_trainable,
    check_causal,
)
from haru_sim.vap.loss import LossTerms, mmvap_loss  # noqa: E402
from haru_sim.vap.model import (  # noqa: E402
    MMVAP,
    N_STATES,
    MMVAPConfig,
    MMVAPOutput,
    face_available_frame,
    latest_face_index,
    load_model,
    save_model,
    speaker_swap_permutation,
)
from haru_sim.vap.streaming import (  # noqa: E402
    FrameOutput,
    StreamingMMVAP,
    face_frames_due,
    stream_offline,
)

__all__ += [
    "MMVAP",
    "N_STATES",
    "AudioEncoder",
    "FaceEncoder",
    "FrameOutput",
    "LoraSettings",
    "LossTerms",
    "MMVAPBatch",
    "MMVAPConfig",
    "MMVAPOutput",
    "PretrainedBackbone",
    "StreamingMMVAP",
    "apply_lora",
    "assert_new_layers_trainable",
    "augment",
    "check_causal",
    "face_available_frame",
    "face_frames_due",
    "latest_face_index",
    "load_model",
    "mmvap_loss",
    "modality_dropout",
    "save_model",
    "speaker_swap_permutation",
    "stream_offline",
    "swap_speakers",
]
