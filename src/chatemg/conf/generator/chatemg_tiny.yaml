# A ChatEMG small enough for tests and the smoke experiment: seconds to train on CPU. Not a
# usable generator; it exercises every code path.
_target_: chatemg.generators.chatemg.ChatEMGGenerator
_convert_: all
model:
  _target_: chatemg.generators.networks.model.preset
  name: chatemg_tiny
  block_size: ${oc.select:window.length,256}  # the contexts it learns: the job's windows
train:
  _target_: chatemg.generators.networks.recipe.TrainConfig
  lr: 3.0e-3
  # the step budget: the experiment's (budget.generator_train), else this recipe's
  max_steps: ${oc.select:budget.generator_train.max_steps,30}
  batch_size: ${oc.select:budget.generator_train.batch_size,16}
  warmup_steps: ${oc.select:budget.generator_train.warmup_steps,5}
  val_every_steps: ${oc.select:budget.generator_train.val_every_steps,10}
  val_batches: ${oc.select:budget.generator_train.val_batches,2}
  patience: ${oc.select:budget.generator_train.patience,2}
  snapshot_steps: ${oc.select:budget.generator_train.snapshot_steps,[]}  # see chatemg.yaml
  progress_bar: false
snapshot: ${oc.select:budget.generator_snapshot,null}
temperature: 0.8
top_k: 200
display:
  label: ChatEMG (tiny)
  order: 70
  primary: true  # a ChatEMG model: its comparisons make a table's primary family
  colour: C8
