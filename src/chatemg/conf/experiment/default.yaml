# @package _global_
# What `chatemg-bench` and `make bench` run: the simulator, the three scenarios x all
# classifiers x methods (36 jobs) with the CPU generator, sized for a first run that fits a
# coffee break on 2 cores; experiment=simulated is the same study at full size. Cut from its
# sizes: 3 simulated subjects (of 5; two adapted to, two folds in the subject scenario),
# 64-step windows with 38-step prompts (the paper's 256/150 scaled, as experiment=smoke:
# training the generator on 256-step contexts was most of the time), 30 synthetic windows per
# intent (of 50), generators trained for 30 steps of batch 16 (of 40 of 32), generator quality
# on 10 query windows of one recording with 4 completions each (of 20 of two, 8), 10
# transformer epochs (of 30) and t-SNE at sklearn's least 250 iterations (of 1000). Kept: two
# intent-inferral recordings per subject adapted to. The generators and synthetic windows are
# made once and shared by the classifiers.
defaults:
  - override /data: simulated
  - override /generator: chatemg

data:
  options:
    n_subjects: 3
    recordings_per_condition: 2
window:
  length: 64
prompt_length: 38
scenario:
  spec:
    max_infer_per_subject: 2
    held_out_subjects: [S1, S2]
budget:
  transformer_epochs: 10
  generator_train:  # applies to the generators that train (not to augmentations)
    max_steps: 30
    batch_size: 16
    val_every_steps: 15
    val_batches: 4
n_synthetic: 30
nrmse_windows: 10
nrmse_recordings: 1
quality_samples: 4
tsne_max_iter: 250

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      scenario: condition,session,subject
      classifier: lda,rf,transformer
      method: self,self_balanced,finetune,synthetic
