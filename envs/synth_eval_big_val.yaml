# The validation half of the large held-out synthetic corpus (envs/synth_eval_big.yaml): the 18
# sessions of `haru-sim corpus synth --seed 2 --minutes 360 --splits 0,0.15,0.85` that go to the
# validation split, written by the same command with `--only-splits validation` into a folder
# of their own (corpora/synth_eval_big_val), so the test split's files are never rewritten.
# The same sessions, byte for byte, as the whole corpus has there; faces and the audio+face
# model's outputs made as for the test split (envs/README.md). For `haru-sim tune` only.
corpus: corpora/synth_eval_big_val
split: validation
episode_seconds: 60.0
perception: precomputed
annotations: corpora/synth_eval_big_val/annotations
control_hz: 20.0
