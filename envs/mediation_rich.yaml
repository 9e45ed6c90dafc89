# Mediation-rich: the demo's evaluation corpus, corpora/synth_demo (written by `haru-sim demo`:
# its test split; the validation half, on which agents/*_tuned.yaml were tuned, by the same
# `corpus synth` command without --only-splits). What it changes from `default`, and why:
# - timing `mediation_rich` (haru_sim/dialogue/synth/timing.py, MEDIATION_RICH) instead of the
#   Switchboard-fitted default: turns of about 3 s instead of 11 s and about 40 long mutual
#   silences an hour instead of 3, so a 60 s window holds some 16 floor transfers and often an
#   opportunity to intervene; on Switchboard-like timing a mediator has almost nothing to do;
# - cues at the matched strength (`haru-sim demo --cue-strength`'s default), at which the
#   shipped audio+face model's held-out S/H F1 is near the seed paper's real-data 0.85
#   (docs/figures/cue_strength_events.md), instead of full strength, where it is 0.98 and the
#   gains measured are inflated.
# Commands (from the repository root):
#   haru-sim corpus synth --out corpora/synth_demo --minutes 42 --seed 1 --splits 0,0.5,0.5 \
#       --timing mediation_rich --cue-strength 0.3
#   haru-sim corpus faces corpora/synth_demo
#   haru-sim vap annotate --corpus corpora/synth_demo \
#       --model assets/mmvap/synth_audio_face/model.pt --out corpora/synth_demo/annotations
corpus: corpora/synth_demo
split: test
annotations: corpora/synth_demo/annotations
episode_seconds: 60.0
perception: precomputed
