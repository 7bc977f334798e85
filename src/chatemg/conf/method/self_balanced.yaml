# Train on the support set alone, resampled so that every intent counts equally (each smaller
# intent's windows drawn again, seeded, up to the largest intent's count): the Self control for
# the synthetic method's equal number of windows per intent, without synthetic data.
name: self_balanced
class: chatemg.bench.methods.BalancedSelfMethod
display:
  label: Self (balanced)
  order: 20
  colour: C0
