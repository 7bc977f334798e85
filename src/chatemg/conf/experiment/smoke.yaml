# @package _global_
# The smallest study that exercises everything: simulator (3 subjects, one recording per
# condition), the condition scenario, a tiny generator, 30 synthetic windows per intent,
# the four classifiers (LDA on the window and on its features, RF, transformer) x methods
# (16 jobs, Self (balanced) among them so the report has its headline). Used by the tests, so
# it is cut to run in about a minute on 2 cores: 64-step windows and prompts, so 64-step
# generator contexts (training a model on 256-step contexts was most of its time), 2
# completions per quality prompt, 1 transformer epoch (2 to adapt), 25 trees per forest,
# t-SNE at sklearn's least 250 iterations. The paper's 256/150 windows are what every other
# experiment runs.
defaults:
  - override /data: simulated
  - override /scenario: condition
  - override /generator: chatemg_tiny

data:
  options:
    n_subjects: 3
    recordings_per_condition: 1
window:
  length: 64
prompt_length: 38
n_synthetic: 30
nrmse_windows: 10
nrmse_recordings: 1
quality_samples: 2
tsne_max_iter: 250
budget:
  transformer_epochs: 1
  transformer_adapt_epochs: 2
  forest_trees: 25

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      classifier: lda,lda_features,rf,transformer
      method: self,self_balanced,finetune,synthetic
