# High perception latency: the MM-VAP outputs reach the policy 500 ms late.
corpus: corpora/synth60
annotations: corpora/synth60/annotations
episode_seconds: 60.0
perception: precomputed
perception_latency_s: 0.5
