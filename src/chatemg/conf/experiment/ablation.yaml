# @package _global_
# The generator's design choices, one knob at a time (conf/ablation/<knob>_<value>.yaml), on a
# public scenario with headroom: CIIL session adaptation (electrode shift), support = the whole
# first motion, queries from the session's later recordings, in experiment=headroom's windows
# (64 steps, 38-step prompts; prompt knob 13/25/38 = the paper's 50/100/150 of 256 scaled to
# the window). Knobs: rotation augmentation, flip, temperature, top-k, prompt length,
# n_synthetic, generator size, value embeddings (smooth/learned), step prior (on/off), and
# kl_weight of the variational generator; references Self and jitter. Each knob's runs are
# tagged ablation_knob / ablation_value, and the report draws
# accuracy and NRMSE against each knob. Cut to fit about an hour on 2 CPU cores: 3 subjects
# (first trial = support, two later trials = queries), LDA and RF, baseline n_synthetic 100,
# generators trained on 64-step contexts for 300 steps of batch 32 as in experiment=headroom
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
  generator_block_size: 64  # model generators learn the 64-step contexts they complete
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
      +ablation: >-
        reference_self,reference_jitter,rotation_on,rotation_off,flip_off,flip_on,
        temperature_0.6,temperature_0.8,temperature_1.0,top_k_50,top_k_200,top_k_none,
        prompt_13,prompt_25,prompt_38,n_synthetic_100,n_synthetic_300,n_synthetic_1000,
        size_cpu,size_large,value_embedding_smooth,value_embedding_learned,
        step_prior_on,step_prior_off,
        kl_weight_0.001,kl_weight_0.01,kl_weight_0.1
