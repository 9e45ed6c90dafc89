# The held-out synthetic evaluation corpus sized for the comparison: at least 100 test sessions
# of 3 minutes (three disjoint 60 s windows each, over 300 windows), so each intervention metric
# rests on a few hundred opportunities, not the demo corpus's few dozen. Not built by default:
# the commands that make it are in envs/README.md ("synth_eval_big"). Seed 2: neither the
# shipped model's training corpus (seed 0) nor the demo's corpus (seed 1). Its validation half,
# for tuning, is envs/synth_eval_big_val.yaml (a folder of its own, so these test files stay as
# they are); agents/*_tuned_big.yaml were tuned there.
corpus: corpora/synth_eval_big
split: test
episode_seconds: 60.0
perception: precomputed
annotations: corpora/synth_eval_big/annotations
control_hz: 20.0
