# Classic augmentation baseline (Um et al. 2017): noise + per-channel scaling of the real
# continuation after the prompt.
_target_: chatemg.generators.augmentation.Jitter
sigma: 8.0
scale_sigma: 0.1
ramp_steps: 10
display:
  label: Jitter
  order: 30
  colour: C4
