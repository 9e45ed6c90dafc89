# One person dominates: a corpus synthesised with dominance 0.8 (speaker A gets longer and more
# turns) on the mediation-rich timing (short turns, many long silences; `make data` writes it):
#   haru-sim corpus synth --out corpora/synth_dominant --minutes 30 --seed 2 --timing mediation_rich \
#       --dominance 0.8 --faces
# and annotate it with `haru-sim vap annotate`. The scorer's dominance opportunities start at a
# 70 % share of the last 60 s (ScoringConfig).
corpus: corpora/synth_dominant
annotations: corpora/synth_dominant/annotations
episode_seconds: 60.0
perception: precomputed
