# @package _global_
# The generator's design choices, one knob at a time (conf/ablation_points.yaml), on a
# public scenario with headroom: CIIL session adaptation (electrode shift), support = the whole
# first motion, queries from the session's later recordings, in experiment=headroom's windows
# (64 steps, 38-step prompts; prompt knob 13/25/38 = the paper's 50/100/150 of 256 scaled to
# the window). Knobs: rotation augmentation, flip, temperature, top-k, prompt length,
# n_synthetic, generator size, value embeddings (smooth/learned), step prior (on/off), and
# kl_weight of the variational generator; references Self (balanced), the control every point
# is read against, Self and jitter. The sweep runs every
# point (+ablation=glob(*); name some to run fewer, e.g. +ablation=reference_self,step_prior_off).
# Each knob's runs are tagged ablation_knob / ablation_value, and the report draws
# accuracy and NRMSE against each knob. Cut to fit about an hour on 2 CPU cores: 3 subjects
# (first trial = support, two later trials = queries), LDA and RF, baseline n_synthetic 100,
# generators trained on the 64-step windows for 300 steps of batch 32 as in experiment=headroom
# (each distinct training config once; sampling knobs reuse the baseline generators, and a
# store shared with headroom reuses its generators). Two joblib workers of one torch thread
# each, as experiment=public.
defaults:
  - override /data: ciil
  - override /scenario: session
  - override /generator: chatemg
  - override /method: synthetic
  - override /hydra/launcher: joblib

window:
  length: 64
  stride: 4
prompt_length: 38
trainer:
  threads: 1  # per worker: 2 workers x 1 thread = the 2 cores

scenario:
  query: later_recordings
  spec:
    held_out_subjects: [subject0, subject1, subject2]
    max_infer_per_subject: 3
n_synthetic: 100
nrmse_windows: 30
nrmse_recordings: 2
budget:
  transformer_epochs: 30
  generator_train:  # applies to the generators that train (not to augmentations)
    max_steps: 300
    batch_size: 32
    val_every_steps: 50
    val_batches: 10
report:
  out: reports/ablation

hydra:
  mode: MULTIRUN
  launcher:
    n_jobs: 2
  sweeper:
    params:
      classifier: lda,rf
      +ablation: glob(*)
