# @package _global_
# The smallest study that exercises everything: simulator (3 subjects, one recording per
# condition), the condition scenario, a tiny generator, 30 synthetic windows per intent,
# all classifiers x methods (9 jobs). Used by the tests; under 3 minutes on 2 cores.
defaults:
  - override /data: simulated
  - override /scenario: condition
  - override /generator: chatemg_tiny

data:
  options:
    n_subjects: 3
    recordings_per_condition: 1
n_synthetic: 30
nrmse_windows: 20
nrmse_recordings: 1
quality_samples: 2
budget:
  transformer_epochs: 5

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      classifier: lda,rf,transformer
      method: self,finetune,synthetic
