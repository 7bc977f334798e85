# @package _global_
# Dose-response (issues 37 and 49): how good must a generator be? Two families, each one
# training run per seed with its raw weights kept at steps 0 (the untrained network: for
# ChatEMG the momentum chain, for the flow a random walk of real-sized steps), 50, 200 and 800
# (budget.generator_train.snapshot_steps), each snapshot a model of its own
# (budget.generator_snapshot), so the four points of a seed share one training and differ in
# how far it went; 2 seeds. On the same quality axis stand the anchors: random walk,
# persistence, nearest and the oracle of held-out real windows (experiment=oracle's split,
# which this experiment inherits with experiment=public's data and scoring settings: Myo
# condition, 8 subjects, 50 synthetic windows per intent, prompts 150 -> 256). The axis is
# the energy-score skill calibrated by the real-vs-real reference (chatemg.report.dose): 0 is
# persistence, 1 what real continuations of the same context score. The families: ChatEMG
# conditioned on the intent (one network per model, a third of the training of per-intent
# networks) and conditional flow matching (generator=flow, one network per intent, at its own
# batch of 32: budget.flow_train). The control is Self (balanced); gains are read over
# subjects, generator seeds averaged, never matched to a seed of Self. Each job's snapshot is
# the param budget.generator_snapshot.
# Cut to fit a session on 2 CPU cores (issue 37's one family at 3 seeds took 99.5 min): one
# intent-inferral recording per subject (the quality rows score 2), 800 steps, early stopping
# off (patience 1000) so that every run reaches its last snapshot, 2 seeds. Three commands
# from one commit, the models first:
#   chatemg-bench experiment=scaling
#   CHATEMG_JOIN_SWEEP=<its sweep id> chatemg-bench experiment=scaling \
#     +cell=synthetic_random_walk,synthetic_nearest,oracle budget.generator_snapshot=null
#   CHATEMG_JOIN_SWEEP=<its sweep id> chatemg-bench experiment=scaling \
#     +cell=synthetic_persistence,self_balanced budget.generator_snapshot=null seed=0
# The paper-size model is the same experiment on a GPU (benchmarks/gpu_check.sh):
#   chatemg-bench experiment=scaling trainer=gpu generator=chatemg_paper
defaults:
  - oracle
  - _self_

scenario:
  spec:
    max_infer_per_subject: 1
budget:
  generator_train:
    max_steps: 800
    patience: 1000
    snapshot_steps: [0, 50, 200, 800]
  flow_train:  # the flow model's batch (its recipe's); the steps and snapshots are the same
    max_steps: 800
    batch_size: 32
    patience: 1000
  generator_snapshot: 800
report:
  out: reports/scaling

hydra:
  sweeper:
    params:  # merged into oracle's: its keys first (they vary slowest), then these
      +cell: synthetic_chatemg_conditioned,synthetic_flow
      classifier: lda,rf
      scenario: condition
      budget.generator_snapshot: 800,200,50,0  # the training runs first, then read back
      seed: 0,1  # fastest: the two workers train different seeds at once
