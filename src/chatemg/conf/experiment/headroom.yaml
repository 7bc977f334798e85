# @package _global_
# Regimes where methods differ (issue: the paper's protocol is near ceiling on healthy public
# data): CIIL session adaptation (electrode shift between sessions) with support budgets of
# 1.3 s, 2.6 s and the whole first motion, scored on the same recording (the paper) or on the
# session's later recordings, x the three classifiers x self / self_balanced / finetune /
# synthetic (ChatEMG, jitter): 90 jobs. Windows of 64 steps with 38-step prompts everywhere (a
# 1.3 s budget holds no 256-step window), so only the budget changes between tables. Cut to fit
# ~60 minutes on 2 CPU cores: 3 subjects x 3 trials, 300 synthetic windows per intent,
# generators trained on the 64-step windows for 300 steps of batch 32 (trained once, shared by
# every job of the sweep).
# Two joblib workers of one torch thread each, as experiment=public.
defaults:
  - override /data: ciil
  - override /scenario: session
  - override /hydra/launcher: joblib

window:
  length: 64
  stride: 4
prompt_length: 38
trainer:
  threads: 1  # per worker: 2 workers x 1 thread = the 2 cores
scenario:
  spec:
    held_out_subjects: [subject0, subject1, subject2]
    max_infer_per_subject: 3
n_synthetic: 300
nrmse_windows: 50
nrmse_recordings: 3
budget:
  transformer_epochs: 30
  generator_train:  # applies to the generators that train (not to augmentations)
    max_steps: 300
    batch_size: 32
    val_every_steps: 50
    val_batches: 10
report:
  out: reports/headroom

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      scenario.support_seconds: 1.3,2.6,null
      scenario.query: same_recording,later_recordings
      classifier: lda,rf,transformer
      +cell: self,self_balanced,finetune,synthetic_chatemg,synthetic_jitter
