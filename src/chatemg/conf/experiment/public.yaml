# @package _global_
# The public stand-ins under $CHATEMG_DATA_DIR (data=public: condition and subject on
# myoarmband, session on ciil), all classifiers x self/finetune/synthetic with the chatemg,
# variational and jitter generators (45 jobs). Cut to fit ~60 minutes on 2 CPU cores (the
# paper: 1000 synthetic windows per intent, 5 held-out subjects, fully trained generators):
# 3 subjects adapted to in the condition and session scenarios and 2 in the subject scenario,
# 2 intent-inferral recordings each, 100 synthetic windows per intent, NRMSE on 20 query
# windows per intent (8 completions each for the energy score), generators trained for 400
# steps of batch 8, one set per scenario (generator_pool=shared). Generators are still trained
# on every training recording. Sampling costs ~0.12 s per window on 2 cores whether
# one process uses both or two use one each, but the classifiers, windowing and logging are
# mostly single-threaded: two joblib workers of one torch thread each keep both cores busy.
# (200 windows per intent, one worker of two threads: 79 minutes here.)
defaults:
  - override /data: public
  - override /hydra/launcher: joblib

data:
  by_scenario:
    condition:
      spec:
        held_out_subjects: [EvaluationDataset/Female0, EvaluationDataset/Male0, EvaluationDataset/Male1]
    subject:
      spec:
        held_out_subjects: [EvaluationDataset/Female0, EvaluationDataset/Male0]
    session:
      spec:
        held_out_subjects: [subject0, subject1, subject2]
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
n_synthetic: 100
nrmse_windows: 20
nrmse_recordings: 2
report:
  out: reports/public

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      scenario: condition,session,subject
      classifier: lda,rf,transformer
      method: self,finetune,synthetic_chatemg,synthetic_variational,synthetic_jitter
