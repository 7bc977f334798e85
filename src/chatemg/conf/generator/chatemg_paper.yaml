# ChatEMG at the paper's size (preset "chatemg_paper": two branches x 12 blocks, 8 heads,
# 256 wide, dropout 0.2, ~21.5M parameters), with the reference's channel flip. Meant for a
# GPU: the trainer picks the accelerator ("auto" uses one where present).
_target_: chatemg.generators.chatemg.ChatEMGGenerator
_convert_: all
model:
  _target_: chatemg.generators.networks.model.preset
  name: chatemg_paper
  block_size: ${oc.select:window.length,256}  # the contexts it learns: the job's windows
train:
  _target_: chatemg.generators.networks.recipe.TrainConfig
  # the step budget: the experiment's (budget.generator_train), else this recipe's
  max_steps: ${oc.select:budget.generator_train.max_steps,20000}
  batch_size: ${oc.select:budget.generator_train.batch_size,64}
  warmup_steps: ${oc.select:budget.generator_train.warmup_steps,500}
  val_every_steps: ${oc.select:budget.generator_train.val_every_steps,500}
  val_batches: ${oc.select:budget.generator_train.val_batches,50}
  patience: ${oc.select:budget.generator_train.patience,5}
  snapshot_steps: ${oc.select:budget.generator_train.snapshot_steps,[]}  # see chatemg.yaml
  flip: true
  accelerator: auto
snapshot: ${oc.select:budget.generator_snapshot,null}
temperature: 0.8
top_k: 200
max_cache_bytes: 4294967296
# the decoding step, a mode in quotes (chatemg.generators.decoding.engines): "off" the eager
# one; "auto" the static-shape step compiled for calls large enough to repay the compile; or
# the name of an engine that runs the static step (engines.ENGINES: their extras and speeds)
compile: "off"
display:
  label: ChatEMG (paper size)
  order: 60
  primary: true  # a ChatEMG model: its comparisons make a table's primary family
  colour: C7
