# The oracle (haru_sim/policies/oracle.py): the MM-VAP mediator's rules on perfect perception.
# The env block makes the environment give the true voice activity and true next 2 s instead
# of model outputs; it wins over other environment overrides in `haru-sim evaluate`.
description: the mediator on ground-truth perception (the ceiling of the interface)
policy: oracle
params:
  # Faces and audio do not feed ground truth: missing faces or noise are no reason for caution.
  face_weight: 0.0
  snr_weight: 0.0
  # A delayed truth is still late: stay cautious with perception latency.
  latency_weight: 1.0
  # True futures are exact: 0.5 / 0.5 means silent for 2 s, so p_future is as trustworthy as
  # p_now for "nobody will speak".
  quiet_max_p_future: 0.6
  # Every other parameter as in mmvap.yaml (the OracleConfig defaults are MediatorConfig's).
env:
  perception: oracle
