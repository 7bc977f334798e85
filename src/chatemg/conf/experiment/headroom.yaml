# @package _global_
# Where there is room to help (issue 48; design: conf/designs/headroom.yaml, exploratory):
# CIIL session adaptation after the armband was moved, every subject (21), scored on the
# session's later recordings with the new session's oracle (scenario.query=later_oracle: of a
# support recording's later trials the first is held out as the oracle's real windows and
# TSTR's reference, the others are scored; trial_1 and trial_2 of each subject have two or
# more later ones). Two support budgets, each a variant with tables of its own:
#   - the whole first motion (this file): the paper's windows, 256 steps with 150-step prompts;
#   - 1.3 s of each intent (experiment=headroom_short, joined with the override
#     scenario.support_seconds=1.3): 64-step windows with 38-step prompts, since 1.3 s holds
#     no 256-step window.
# Cells: Self, Self (balanced), Fine-tune, ChatEMG, jitter, persistence, the null
# augmentation (Repeat) and the oracle x shrinkage LDA, LDA with cross-validated shrinkage
# (lda_cv) and RF; seeds 0-2 of the cells whose windows or resampling are draws. The
# transformer classifier's own study is experiment=transformer. `make headroom` runs the
# multiruns, joined into one sweep from one commit:
#   chatemg-bench experiment=headroom
#   CHATEMG_JOIN_SWEEP=<id> chatemg-bench experiment=headroom_short scenario.support_seconds=1.3
#   CHATEMG_JOIN_SWEEP=<id> chatemg-bench experiment=headroom seed=1,2 +cell=<drawn>
#   CHATEMG_JOIN_SWEEP=<id> chatemg-bench experiment=headroom_short \
#     scenario.support_seconds=1.3 seed=1,2 +cell=<drawn>
# with <drawn> = synthetic_chatemg,synthetic_jitter,synthetic_persistence,synthetic_repeat,
# oracle,self_balanced. Generators as experiment=confirm's (400 steps of batch 8, one set per
# window length on the CIIL training recordings); not yet run at this size: its wall time on
# 2 cores is to be measured (confirm's CIIL half is the nearest measure).
defaults:
  - override /data: ciil
  - override /scenario: session
  - override /hydra/launcher: joblib

scenario:
  query: later_oracle
  spec:
    held_out_subjects: null
    max_infer_per_subject: null
budget:
  transformer_epochs: 30
  generator_train:
    max_steps: 400
    batch_size: 8
    val_every_steps: 50
    val_batches: 10
trainer:
  threads: 1  # per worker: 2 workers x 1 thread = the 2 cores
n_synthetic: 50
nrmse_windows: 10
nrmse_recordings: 2
report:
  out: reports/headroom
  design: headroom

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      +cell: synthetic_chatemg,synthetic_jitter,synthetic_persistence,synthetic_repeat,oracle,finetune,self,self_balanced
      classifier: lda,lda_cv,rf
