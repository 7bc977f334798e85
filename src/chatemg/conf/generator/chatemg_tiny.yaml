# A ChatEMG small enough for tests and the smoke experiment: seconds to train on CPU. Not a
# usable generator; it exercises every code path.
_target_: chatemg.generators.chatemg.ChatEMGGenerator
_convert_: all
model:
  _target_: chatemg.generators.model.preset
  name: chatemg_tiny
  block_size: 256
train:
  _target_: chatemg.generators.training.TrainConfig
  max_steps: 30
  batch_size: 16
  lr: 3.0e-3
  warmup_steps: 5
  val_every_steps: 10
  val_batches: 2
  patience: 2
  progress_bar: false
temperature: 0.8
top_k: 200
