# @package _global_
# The simulator study at full size: experiment=default's 36 cells (the three scenarios x all
# classifiers x methods, the CPU generator) at the sizes that default cuts for a first run:
# 5 simulated subjects (two adapted to, two folds in the subject scenario), two
# intent-inferral recordings each, the paper's 256-step windows with 150-step prompts, 50
# synthetic windows per intent, generator quality on 20 query windows of two recordings (8
# completions each), generators trained for 40 steps of batch 32, 30 transformer epochs. Most
# of half an hour on 2 cores; the generators and synthetic windows are made once and shared by
# the classifiers.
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
      method: self,self_balanced,finetune,synthetic
