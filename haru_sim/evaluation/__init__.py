"""Evaluation of mediation policies: episodes, bootstrap intervals, tables, sweeps.

- :mod:`~haru_sim.evaluation.runner`: one policy on one dialogue -> its EpisodeScores dict.
- :mod:`~haru_sim.evaluation.bootstrap`: 95 % bootstrap intervals over dialogues, paired
  differences from the baseline.
- :mod:`~haru_sim.evaluation.report`: Markdown, CSV and JSON tables.
- :mod:`~haru_sim.evaluation.evaluate`: every (agent, dialogue, seed), resumable, in parallel.
- :mod:`~haru_sim.evaluation.sweep`: threshold trade-off and perception-latency curves.
"""
