# LDA on per-channel time-domain features of the window (LibEMG's MAV, RMS, WL, SSC on the
# 0..999 envelope: 32 numbers for 8 channels), myoelectric control's usual baseline, with the
# same Ledoit-Wolf shrinkage as classifier=lda. ssc_threshold: a slope sign change counts where
# (x_i - x_{i-1}) * (x_i - x_{i+1}) >= it (1: a turn of the integer envelope, never a flat).
# Fine-tune = mean-adaptive LDA in feature space, as classifier=lda.
_target_: chatemg.classifiers.features.FeatureLDAClassifier
features: [MAV, RMS, WL, SSC]
ssc_threshold: 1.0
shrinkage: auto
mean_weight: 1.0
seed: ${seed}
display:
  label: LDA (features)
  order: 15
