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
    "semantic_loss",
    "tune_threshold",
    "weighted_f1",
    "zero_shot_scores",
]
