# ChatEMG with the channels of a step drawn jointly: generator=chatemg's network, prior,
# learning rate and budget (the defaults below), its draws coupled across the channels of a step
# by a Gaussian copula fitted on the training chunks (coupling: chatemg.generators.coupling), so
# that channel k is drawn conditioned on channels 0..k-1 of that step and each channel's
# distribution stays the network's. The plain rotation draws every channel alone, so its
# generated changes do not correlate across channels at one step; real ones do (issue 49).
# Temperature 1.0, not chatemg's 0.8: chosen on the validation split of the Myo pool
# (benchmarks/generator_quality.md), where 0.8 halves the step size (ratio 0.42-0.59 to the
# real) and 1.0 gives it (0.92-1.03); the recipe's 0.8 was chosen on the energy score, which
# rewards narrow draws near the conditional mean. The copula changes only the draw's random
# numbers, so every decoding step and engine runs it.
# model.joint_channels is the first try at the joint draw (a learned same-step table; measured
# in benchmarks/generator_quality.md: it learned a tenth of the real correlation in the budget).
defaults:
  - chatemg
  - _self_

coupling: true
temperature: 1.0
display:
  label: ChatEMG (joint)
  order: 120
  primary: true  # a ChatEMG model: its comparisons make a table's primary family
  colour: darkcyan  # teal is the flow generator's; C0-C9 are taken
