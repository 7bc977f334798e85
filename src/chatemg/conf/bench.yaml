# chatemg-bench: one job = one benchmark cell (scenario, method, generator, classifier)
# evaluated over all its folds and intent-inferral recordings; experiment= files pin studies.
defaults:
  - data: simulated
  - scenario: condition
  - generator: chatemg
  - classifier: lda
  - method: synthetic
  - trainer: cpu
  - _self_
  - experiment: default

seed: 0
window:
  length: 256
  stride: 8
  single_intent: false
prompt_length: 150
n_synthetic: 1000
pretrain_stride: 32
nrmse_windows: 100
nrmse_recordings: 3
quality_samples: 8  # completions per quality prompt: the energy score compares them
# What a patient feels (docs/sessions.md): on continuous recordings the query is replayed through
# each recording's classifier and the orthosis rule, predicting every stream_every steps (4 =
# 40 ms at 100 Hz, a quarter of the windows of predicting every step: keeps cells cheap).
stream_every: 4
# ... through a controller (docs/sessions.md, "The controller"): reject_below a confidence in
# (0, 1] holds the hand instead of a hesitant prediction (null: none), vote the majority of the
# last N decisions (1: each prediction as it is); the defaults pass every prediction on.
controller:
  reject_below: null
  vote: 1
tsne_max_iter: 1000  # the t-SNE figure's iterations (sklearn's default; 250 is its least)
# An experiment cuts training to its machine with `budget`: transformer_epochs,
# transformer_adapt_epochs, forest_trees and
# generator_train.{max_steps,batch_size,warmup_steps,val_every_steps,val_batches}, which
# conf/classifier/{transformer,rf}.yaml and the generators that train read (augmentations
# have nothing to train). Model generators learn contexts of window.length steps.

tracking:
  uri: ${oc.env:MLFLOW_TRACKING_URI,sqlite:///mlflow.db}
  experiment: chatemg
store: ${oc.env:CHATEMG_STORE,.chatemg/generators}
# where a multirun writes its report when it ends (chatemg-report rebuilds it from MLflow)
report:
  out: reports/${sweep_id}
  html: false         # true: also log the one-file HTML report to MLflow (a report run)
  run_figures: false  # true: also log the per-run t-SNE and sample panels there
  margin: 2.0         # percentage points: the smallest difference that matters (equivalence)
  design: null        # a study design's families to decide (conf/designs/<name>.yaml)
sweep_id: ${chatemg_sweep_id:}

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}-${sweep_id}
  sweep:
    dir: multirun/${sweep_id}
    subdir: ${hydra.job.num}
  callbacks:
    tracking:
      _target_: chatemg.bench.callbacks.TrackingCallback
  # `chatemg-bench --help`: the config groups and the commands to start from, not Hydra's
  # default page ("app is powered by Hydra"); --hydra-help still shows Hydra's own flags.
  help:
    app_name: chatemg-bench
    header: |
      chatemg-bench: one benchmark cell (scenario, method, generator, classifier) per job, every
      job an MLflow run; a multirun is a sweep that ends by writing its report (docs/reports.md).
    footer: |
      Examples:
        chatemg-bench                                 # experiment=default on the simulator
        chatemg-bench experiment=public               # the public stand-ins ($$CHATEMG_DATA_DIR)
        chatemg-bench experiment=single scenario=subject method=synthetic generator=jitter
      Each group's options are conf/<group>/*.yaml (src/chatemg/conf/README.md); override any
      value with key=value, print the composed config with --cfg job.
    template: |
      ${hydra.help.header}
      Config groups (pick one with group=option):
      $APP_CONFIG_GROUPS
      ${hydra.help.footer}
