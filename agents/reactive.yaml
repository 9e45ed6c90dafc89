# The reactive silence baseline (haru_sim/policies/reactive.py): no prediction.
description: gaze follows the voice-active person after a hangover; prompts after a fixed silence
policy: reactive
params:
  # Seconds a person must be voice-active (va_prob > va_threshold) before the gaze goes to them.
  hangover_s: 0.3
  # Seconds of mutual silence before the robot prompts (deployed systems wait 0.5-2 s).
  silence_threshold_s: 2.0
  # No second prompt within this many seconds of the last one.
  min_seconds_between_interventions: 5.0
  # va_prob above this counts as speaking.
  va_threshold: 0.5
env: {}
