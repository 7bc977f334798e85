# The variational regression alternative (METHOD.md section 4): ChatEMG's backbone with a head
# predicting the mean and log-variance of the next channel-1 value; loss = reconstruction +
# kl_weight x KL (the natural ablation: small weights collapse the spread, large ones pull
# samples to the prior). Sampled from the predicted Gaussian, rounded and clipped to 0..999.
_target_: chatemg.generators.variational.VariationalGenerator
_convert_: all
model:
  _target_: chatemg.generators.variational.variational_preset
  name: chatemg
  kl_weight: 0.01
train:
  _target_: chatemg.generators.training.TrainConfig
  rotations: 8
  flip: false
temperature: 1.0
