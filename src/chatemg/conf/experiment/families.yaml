# @package _global_
# The two new generator families beside today's ChatEMG (issue 49 items 2 and 4; design:
# conf/designs/families.yaml, exploratory): ChatEMG with the channels of a step drawn jointly
# (generator=chatemg_joint) and conditional flow matching (generator=flow), at the
# confirmatory study's dose and protocol (experiment=confirm: Myo condition adaptation, every
# EvaluationDataset subject, the query cut for the oracle arm, 50 synthetic windows per intent,
# windows labelled by their last step, LDA, LDA on features and RF), beside ChatEMG, the
# trivial generators (persistence, random walk, nearest: TSTR's floor), the oracle (which gives
# tstr_real, TSTR's reference) and Self (balanced). One intent-inferral recording a subject
# (Test0; confirm scores two), seed 0: a second recording's windows would double the sweep. The ChatEMG generators and windows are
# experiment=confirm's (the same keys: a store shared with that sweep reuses them,
# CHATEMG_STORE). The flow model trains at its own budget (budget.flow_train: its yaml's 1200
# steps of 32 windows), not ChatEMG's 400 of 8, which would leave it a twelfth of the windows
# (benchmarks/flow_generator.md, "The budget under an experiment"). The CIIL session half
# joins the same sweep with the overrides experiment=confirm_session makes to confirm (no
# oracle there: a CIIL recording has one query motion):
#   chatemg-bench experiment=families
#   CHATEMG_JOIN_SWEEP=<id> chatemg-bench experiment=families data=ciil scenario=session \
#     scenario.query=same_recording +cell=synthetic_chatemg_joint,synthetic_flow,\
#     synthetic_chatemg,synthetic_persistence,synthetic_random_walk,synthetic_nearest,\
#     self_balanced classifier=lda,lda_features,rf
defaults:
  - confirm
  - _self_

scenario:
  spec:
    max_infer_per_subject: 1
budget:
  flow_train:
    max_steps: 1200
    batch_size: 32
    warmup_steps: 50
    val_every_steps: 100
    val_batches: 20
report:
  out: reports/families
  design: families

hydra:
  sweeper:
    params:
      # the jobs that train the new generators first (one each on the two workers), the cheap
      # ones last
      +cell: synthetic_chatemg_joint,synthetic_flow,synthetic_chatemg,synthetic_persistence,synthetic_random_walk,synthetic_nearest,oracle,self_balanced
      classifier: lda,lda_features,rf
