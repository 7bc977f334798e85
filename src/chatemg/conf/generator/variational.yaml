# The variational regression alternative (docs/method.md section 4): ChatEMG's backbone with a head
# predicting the mean and log-variance of the next channel-1 value; loss = reconstruction +
# kl_weight x KL (the natural ablation: small weights collapse the spread, large ones pull
# samples to the prior). Sampled from the predicted Gaussian, rounded and clipped to 0..999.
_target_: chatemg.generators.variational.VariationalGenerator
_convert_: all
model:
  _target_: chatemg.generators.variational.variational_preset
  name: chatemg
  block_size: ${oc.select:window.length,256}  # the contexts it learns: the job's windows
  kl_weight: 0.01
train:
  _target_: chatemg.generators.networks.recipe.TrainConfig
  rotations: 8
  flip: false
  # the step budget: the experiment's (budget.generator_train), else this recipe's
  max_steps: ${oc.select:budget.generator_train.max_steps,600}
  batch_size: ${oc.select:budget.generator_train.batch_size,64}
  warmup_steps: ${oc.select:budget.generator_train.warmup_steps,50}
  val_every_steps: ${oc.select:budget.generator_train.val_every_steps,100}
  val_batches: ${oc.select:budget.generator_train.val_batches,20}
  patience: ${oc.select:budget.generator_train.patience,3}
  snapshot_steps: ${oc.select:budget.generator_train.snapshot_steps,[]}  # see chatemg.yaml
temperature: 1.0
display:
  label: Variational
  order: 20
  colour: C3
