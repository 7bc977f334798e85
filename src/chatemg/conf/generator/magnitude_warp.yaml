# Classic augmentation baseline (Um et al. 2017): each channel times a smooth random curve.
_target_: chatemg.generators.augmentation.MagnitudeWarp
sigma: 0.2
knots: 4
display:
  label: Magnitude warp
  order: 40
  colour: C5
