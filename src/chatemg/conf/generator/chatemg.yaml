# ChatEMG, CPU-sized: the paper's architecture (two branches, tied single-linear head) at
# 4 blocks x 4 heads x 64 wide (~1.0M parameters, preset "chatemg"), so one intent model
# trains in minutes on 2 cores. Training follows TrainConfig's defaults (the reference's
# optimiser, a CPU step budget); override any field, e.g. generator.train.max_steps=1000.
_target_: chatemg.generators.chatemg.ChatEMGGenerator
_convert_: all
model:
  _target_: chatemg.generators.model.preset
  name: chatemg
train:
  _target_: chatemg.generators.training.TrainConfig
  rotations: 8
  flip: false
temperature: 0.8
top_k: 200
