# Where there is room to help (issue 48; experiment=headroom): exploratory - its regimes were
# found by looking (reports/headroom before it), so its verdicts describe, they do not confirm.
# The same symmetric rules, floors and power as the confirmatory design.
kind: exploratory
classifiers: [lda, lda_cv, rf]
pooled: []
primary:
  - {contrast: [ChatEMG, Self (balanced)], metric: accuracy}
secondary:
  - {contrast: [ChatEMG, Repeat (null)], metric: accuracy}
  - {contrast: [ChatEMG, Jitter], metric: accuracy}
  - {contrast: [ChatEMG, Persistence], metric: accuracy}
  - {contrast: [ChatEMG, Fine-tune], metric: accuracy}
  - {contrast: [Oracle (real), Self (balanced)], metric: accuracy}
exploratory:
  - {contrast: [Repeat (null), Self (balanced)], metric: accuracy}
  - {contrast: [ChatEMG, Self (balanced)], metric: balanced_accuracy}
headroom: {generator: ChatEMG, bound: Oracle (real), control: Self (balanced)}
