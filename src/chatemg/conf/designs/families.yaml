# The new generator families beside ChatEMG (issue 49; experiment=families): exploratory - the
# joint draw and the flow model were built to fix what earlier reports found, so their
# verdicts describe, they do not confirm. The same symmetric rules, floors and power as the
# confirmatory design.
kind: exploratory
classifiers: [lda, lda_features, rf]
pooled: []
primary:
  - {contrast: [ChatEMG (joint), Self (balanced)], metric: accuracy}
  - {contrast: [Flow matching, Self (balanced)], metric: accuracy}
secondary:
  - {contrast: [ChatEMG (joint), ChatEMG], metric: accuracy}
  - {contrast: [Flow matching, ChatEMG], metric: accuracy}
  - {contrast: [ChatEMG, Self (balanced)], metric: accuracy}
  - {contrast: [ChatEMG (joint), Persistence], metric: accuracy}
  - {contrast: [Flow matching, Persistence], metric: accuracy}
  - {contrast: [Oracle (real), Self (balanced)], metric: accuracy}
exploratory:
  - {contrast: [ChatEMG (joint), Self (balanced)], metric: balanced_accuracy}
  - {contrast: [Flow matching, Self (balanced)], metric: balanced_accuracy}
headroom: {generator: ChatEMG (joint), bound: Oracle (real), control: Self (balanced)}
