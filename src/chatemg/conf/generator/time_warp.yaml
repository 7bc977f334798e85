# Classic augmentation baseline (Um et al. 2017): the continuation on a smooth random clock.
_target_: chatemg.generators.augmentation.TimeWarp
sigma: 0.2
knots: 4
display:
  label: Time warp
  order: 50
  colour: C6
