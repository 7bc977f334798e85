# @package _global_
# The confirmatory study (issue 47; its design, fixed before the run: docs/method.md section
# 11). Every subject the data hold, ChatEMG - Self (balanced) at the session's default count
# (50 synthetic windows per intent), windows labelled by their last step (the protocol the
# stream sees), shrinkage LDA, LDA on features and RF, on two disjoint datasets:
#   - Myo Armband condition adaptation (this file): every EvaluationDataset subject, Test0 and
#     Test1, the query cut for the oracle arm (scenario.query=oracle_split: the first held-out
#     query motion is the oracle's, every method is scored on the other two);
#   - CIIL session adaptation (experiment=confirm_session, joined into the same sweep): every
#     subject's first later trial, scored on its query rep (CIIL's recordings have one query
#     motion, so no oracle there).
# Cells: Self, Self (balanced), Fine-tune, ChatEMG, jitter, persistence, the null augmentation
# (Repeat) and the oracle; seeds 0, 1, 2 of every cell whose windows or resampling are draws
# (ChatEMG, jitter, persistence, Repeat, the oracle, Self (balanced)), 0 of the others. The
# report reads the families the design names (report.design), nothing chosen after the run.
# Subject lists come from the data (held_out_subjects null: every subject with an
# intent-inferral recording). Four multiruns from one commit, joined into one sweep
# (`make confirm` runs them in this order):
#   chatemg-bench experiment=confirm
#   CHATEMG_JOIN_SWEEP=<id> chatemg-bench experiment=confirm_session
#   CHATEMG_JOIN_SWEEP=<id> chatemg-bench experiment=confirm seed=1,2 \
#     +cell=synthetic_chatemg,synthetic_jitter,synthetic_persistence,synthetic_repeat,oracle,self_balanced
#   CHATEMG_JOIN_SWEEP=<id> chatemg-bench experiment=confirm_session seed=1,2 \
#     +cell=synthetic_chatemg,synthetic_jitter,synthetic_persistence,synthetic_repeat,self_balanced
# Generators, budget and threads are experiment=public's (400 steps of batch 8, one set per
# scenario on its whole training pool); generator quality is not this study's question, so it
# is scored on 10 query windows per intent of 2 recordings.
defaults:
  - override /data: myoarmband
  - override /scenario: condition
  - override /hydra/launcher: joblib

scenario:
  query: oracle_split
  spec:
    held_out_subjects: null
    max_infer_per_subject: 2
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
  out: reports/confirm
  design: confirm  # its families: conf/designs/confirm.yaml (docs/method.md section 11)

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    # the jobs that train and sample the generators first, the cheap ones last
    params:
      +cell: synthetic_chatemg,synthetic_jitter,synthetic_persistence,synthetic_repeat,oracle,finetune,self,self_balanced
      classifier: lda,lda_features,rf
