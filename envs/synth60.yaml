# The default scenario on the 60-minute synthetic corpus `make data` writes (corpora/synth60, the
# shipped MM-VAP models' training corpus, with the audio+face model's outputs in
# corpora/synth60/annotations): more dialogues for RL training than the built-in corpus. Its
# timing is `mediation_rich` (the defaults before the Switchboard fit: short turns, many long
# silences), so `make data` writes it with `corpus synth --timing mediation_rich`.
corpus: corpora/synth60
split: train
episode_seconds: 60.0
perception: precomputed
annotations: corpora/synth60/annotations
