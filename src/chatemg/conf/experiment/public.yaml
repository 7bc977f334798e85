# @package _global_
# The public stand-ins under $CHATEMG_DATA_DIR (data=public: condition and subject on
# myoarmband, session on ciil), LDA on the window, LDA on its features (lda_features: the field's
# standard baseline, issue 39) and random forest x self/self_balanced/finetune/synthetic
# with the chatemg and jitter generators and the trivial ones it must beat downstream too
# (persistence, random_walk, nearest: issue 28): 72 jobs at seed 0, then seeds 1 and 2 of
# every cell whose windows are random draws - ChatEMG, jitter, random walk, nearest (issue 25:
# a generator's own variance enters every interval; issue 35: the trivial generators and
# jitter get the same seeds as ChatEMG, or ChatEMG's seed-averaged row would be compared with
# one draw of theirs) - as 72 more jobs that join the sweep (Hydra's sweeper runs one product;
# seeds of the deterministic cells would add jobs that only repeat a number). Both commands
# from one commit, so the report holds one (issue 35 item 6):
#   chatemg-bench experiment=public
#   CHATEMG_JOIN_SWEEP=<its sweep id> chatemg-bench experiment=public \
#     +cell=synthetic_chatemg,synthetic_jitter,synthetic_random_walk,synthetic_nearest seed=1,2
# The transformer classifier is left out so the sweep fits a session: it trains up to 30
# epochs per recording, and again for each TSTR/TRTR control; add it with
# classifier=lda,rf,transformer where the time allows.
# 8 subjects adapted to in every scenario (of 18 myoarmband / 21 ciil; the paper: 5 held-out
# subjects), 2 intent-inferral recordings each (the subject is the unit of every test: with 8
# subjects the smallest one-sided signed-rank p is 1/256).
# Cut to fit a session on 2 CPU cores (measured at one seed before lda_features: 45 min from a
# fresh store for 48 jobs, sweep 20261218-074544-e25481, 37 of them ChatEMG's training and
# sampling, which the seeds multiply; lda_features' 24 jobs reuse the generators and windows
# the others make and fit a 32-feature LDA; the paper: 1000 synthetic windows per intent, fully
# trained generators):
# 50 synthetic windows per intent, generator quality on 20 query windows per intent of 2
# recordings (8 completions each for the energy score), generators trained for 400 steps of
# batch 8, one set per scenario
# (generator_pool=shared) on every training recording the scenario's pool holds. The variational
# generator is not in this sweep: its training and sampling were a third of the sweep's time
# (measured: ~15 min of one worker per scenario for its LDA job alone); it is compared in
# experiment=ablation (kl_weight knob) and runs here with +cell=synthetic_variational. Sampling
# is the cost that grows with subjects: 48 recordings x 3 intents x 52 windows (4 prompts x 13
# completions) = 7 488 windows, at ~5.5 windows/s per worker (one thread, 150-step prompts to
# 256).
# Two joblib workers of one torch thread each keep both cores busy (the classifiers,
# windowing and logging are mostly single-threaded).
defaults:
  - override /data: public
  - override /hydra/launcher: joblib

data:
  by_scenario:
    condition:
      spec:
        held_out_subjects: &myo_subjects
          - EvaluationDataset/Female0
          - EvaluationDataset/Female1
          - EvaluationDataset/Male0
          - EvaluationDataset/Male1
          - EvaluationDataset/Male2
          - EvaluationDataset/Male3
          - EvaluationDataset/Male4
          - EvaluationDataset/Male5
    subject:
      spec:
        held_out_subjects: *myo_subjects
    session:
      spec:
        held_out_subjects: [subject0, subject1, subject2, subject3, subject4, subject5, subject6, subject7]
scenario:
  spec:
    max_infer_per_subject: 2
budget:
  transformer_epochs: 30
  generator_train:  # applies to the generators that train (not to augmentations)
    max_steps: 400  # 3200 windows seen, as the former 100 steps x 32 (issue 14's sweep)
    batch_size: 8
    val_every_steps: 50
    val_batches: 10
trainer:
  threads: 1  # per worker: 2 workers x 1 thread = the 2 cores
n_synthetic: 50
nrmse_windows: 20
nrmse_recordings: 2
report:
  out: reports/public

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    # Launch order (the first parameter varies slowest): the jobs that train and sample the
    # generators first (ChatEMG's, then the cheap ones: jitter and the trivial generators, which
    # learn in no time and sample with numpy), two scenarios at once, then the longest jobs
    # (transformer cells) down to the shortest, so the two workers finish together. Within a
    # scenario, jobs that need the same models or windows make different ones first
    # (GeneratorStore.without_waiting). A cell is a method and, for the synthetic method, its
    # generator (chatemg/conf/__init__.py), so the baselines run once, not once per generator.
    params:
      +cell: synthetic_chatemg,synthetic_jitter,synthetic_random_walk,synthetic_nearest,synthetic_persistence,finetune,self,self_balanced
      classifier: lda,lda_features,rf
      scenario: condition,session,subject
