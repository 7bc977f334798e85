# Train on the support set alone, resampled so that every intent counts equally (each smaller
# intent's windows drawn again, seeded, up to the largest intent's count): the Self control for
# the synthetic method's equal number of windows per intent, without synthetic data.
name: self_balanced
class: chatemg.bench.methods.BalancedSelfMethod
display:
  label: Self (balanced)
  short: Self (bal.)  # where a column header names it
  order: 20
  control: true  # what a report reads every other row against (its headline)
  colour: C0
