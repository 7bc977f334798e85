# A second generator family (issue 49): conditional flow matching in the manner of EMGFlow
# (Jiang, Dai & Han 2026), prompted as ChatEMG is. One model per intent completes the window's
# last window.length - prompt_length steps, all 8 channels at once, from the first
# prompt_length steps (kept exactly): a bidirectional transformer over patches of 8 steps x 8
# channels (4 blocks x 4 heads x 128 wide, ~1.1M parameters), the prompt's tokens encoded once,
# the continuation's modulated by the flow time; rectified-flow loss (straight paths from
# N(0, I) to the continuation's one-step changes, the first from the last prompt step, in
# units of their RMS over the training chunks: untrained, it is a random walk of real-sized
# steps; model.space=offsets, the offsets from the last prompt step, is the alternative, whose
# samples step far too wide); sampled by 4 midpoint steps (8 velocity evaluations), summed onto
# the prompt's last step, rounded and clipped to 0..999 (chatemg.generators.flow). Trained with the project's Lightning recipe
# (split by chunk, the 8 rotations, AdamW warmup + cosine, early stopping).
# Its own budget, where no experiment sets one (budget.generator_train): 1200 steps of 32
# windows, sized so that the three models of a fold train within issue 49's 15 minutes on 2
# cores (what they take: benchmarks/flow_generator.md). An experiment's budget replaces it, as
# for every generator that trains; the experiments' budgets were sized for ChatEMG, whose
# every window gives 256 next-value targets, where a flow model's gives one continuation, so
# an experiment's budget.flow_train, where it sets one, comes first (experiment=families).
_target_: chatemg.generators.flow.FlowGenerator
_convert_: all
model:
  _target_: chatemg.generators.flow.FlowConfig
  block_size: ${oc.select:window.length,256}  # the windows it completes: the job's
  prompt_length: ${oc.select:prompt_length,150}  # the prompt it learns: the job's
  patch: 8
  n_layer: 4
  n_head: 4
  n_embd: 128
  dropout: 0.0
  space: changes  # the flow's data space: one-step changes (or offsets from the prompt's end)
train:
  _target_: chatemg.generators.networks.recipe.TrainConfig
  rotations: 8
  flip: false
  lr: 1.0e-3
  warmup_fraction: 0.025
  # the step budget: the experiment's for the flow model (budget.flow_train), else its budget
  # for every generator (budget.generator_train), else this recipe's
  max_steps: ${oc.select:budget.flow_train.max_steps,${oc.select:budget.generator_train.max_steps,1200}}
  batch_size: ${oc.select:budget.flow_train.batch_size,${oc.select:budget.generator_train.batch_size,32}}
  warmup_steps: ${oc.select:budget.flow_train.warmup_steps,${oc.select:budget.generator_train.warmup_steps,50}}
  val_every_steps: ${oc.select:budget.flow_train.val_every_steps,${oc.select:budget.generator_train.val_every_steps,100}}
  val_batches: ${oc.select:budget.flow_train.val_batches,${oc.select:budget.generator_train.val_batches,20}}
  patience: ${oc.select:budget.flow_train.patience,${oc.select:budget.generator_train.patience,3}}
  # a dose-response's steps (experiment=scaling): the run's raw weights kept at each
  snapshot_steps: ${oc.select:budget.generator_train.snapshot_steps,[]}
# which of those steps this job's generator is (null: the run's best weights)
snapshot: ${oc.select:budget.generator_snapshot,null}
steps: 4  # midpoint steps from noise to data
solver: midpoint  # or euler (one velocity per step)
display:
  label: Flow matching
  order: 15  # a model family beside ChatEMG, before the variational and the augmentations
  colour: teal  # C0-C9 are taken
