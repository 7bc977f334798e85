# @package _global_
# What `chatemg-bench` and `make bench` run: the simulator, the three scenarios, all
# classifiers x methods (27 jobs) with the CPU generator. Sized for ~15 minutes on 2 cores:
# two subjects adapted to (two folds in the subject scenario), two intent-inferral recordings
# each, 50 synthetic windows per intent, and a short generator training (40 steps of batch 32);
# the generators and synthetic windows are made once and shared by the classifiers.
defaults:
  - override /data: simulated
  - override /generator: chatemg

data:
  options:
    n_subjects: 5
    recordings_per_condition: 2
scenario:
  spec:
    max_infer_per_subject: 2
    held_out_subjects: [S1, S2]
budget:
  transformer_epochs: 30
  generator_train:  # applies to the generators that train (not to augmentations)
    max_steps: 40
    batch_size: 32
    warmup_steps: 10
    val_every_steps: 20
    val_batches: 8
n_synthetic: 50
nrmse_windows: 20
nrmse_recordings: 2

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      scenario: condition,session,subject
      classifier: lda,rf,transformer
      method: self,finetune,synthetic
