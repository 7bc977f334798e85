# ChatEMG, CPU-sized: the paper's architecture (two branches, tied single-linear head) at
# 4 blocks x 4 heads x 64 wide (~1.0M parameters, preset "chatemg"), with the recipe that
# converges in a CPU budget (the sweeps in benchmarks/generator_sweep.md): value embeddings
# initialised smooth in the value (model.value_embedding=smooth; "learned" is the reference and
# an ablation point), a momentum step prior (model.step_prior with model.momentum_reach=20: a
# learned logit per change from the current value for each previous change -20..20, started at
# the training chunks' two-step Markov chain of changes, so the model starts at the momentum
# floor and trains on what the context adds; issue 28's diagnosis in
# benchmarks/generator_quality.md; reach 0 is the plain change histogram, off the reference,
# both ablation points), no dropout, peak learning rate 3e-3 (1e-2 overfits from the prior's start within 100
# steps), 2.5% of the steps warming up, and batches of 8 (more, smaller steps beat fewer,
# larger ones at the same windows seen).
# Re-chosen on a validation split of the pool, no intent-inferral recording read (docs/method.md
# "Choosing a recipe"; benchmarks/generator_quality.md): unchanged.
# Its step budget is the experiment's (budget.generator_train) where one sets it.
_target_: chatemg.generators.chatemg.ChatEMGGenerator
_convert_: all
model:
  _target_: chatemg.generators.networks.model.preset
  name: chatemg
  block_size: ${oc.select:window.length,256}  # the contexts it learns: the job's windows
  value_embedding: smooth
  step_prior: true
  momentum_reach: 20
  dropout: 0.0
train:
  _target_: chatemg.generators.networks.recipe.TrainConfig
  rotations: 8
  flip: false
  lr: 3.0e-3
  warmup_fraction: 0.025
  # the step budget: the experiment's (budget.generator_train), else this recipe's
  max_steps: ${oc.select:budget.generator_train.max_steps,600}
  batch_size: ${oc.select:budget.generator_train.batch_size,8}
  warmup_steps: ${oc.select:budget.generator_train.warmup_steps,50}
  val_every_steps: ${oc.select:budget.generator_train.val_every_steps,100}
  val_batches: ${oc.select:budget.generator_train.val_batches,20}
  patience: ${oc.select:budget.generator_train.patience,3}
  # a dose-response's steps (experiment=scaling): the run's raw weights kept at each
  snapshot_steps: ${oc.select:budget.generator_train.snapshot_steps,[]}
# which of those steps this job's generator is (null: the run's best weights)
snapshot: ${oc.select:budget.generator_snapshot,null}
temperature: 0.8
top_k: 200
# the decoding step, a mode in quotes (chatemg.generators.decoding.engines): "off" the eager
# one; "auto" the static-shape step compiled for calls large enough to repay the compile; or
# the name of an engine that runs the static step (engines.ENGINES: their extras and speeds)
compile: "off"
display:
  label: ChatEMG
  order: 10
  primary: true  # a ChatEMG model: its comparisons make a table's primary family
  colour: C2
