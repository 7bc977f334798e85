# The transformer classifier's study (issue 48 item 4; experiment=transformer): exploratory.
# Is the transformer's gain ChatEMG's? ChatEMG against the arms that add the same number of
# windows with nothing learned (jitter, persistence, Repeat: the support's own windows).
kind: exploratory
classifiers: [transformer]
pooled: []
primary:
  - {contrast: [ChatEMG, Self (balanced)], metric: accuracy}
secondary:
  - {contrast: [ChatEMG, Jitter], metric: accuracy}
  - {contrast: [ChatEMG, Persistence], metric: accuracy}
  - {contrast: [ChatEMG, Repeat (null)], metric: accuracy}
  - {contrast: [ChatEMG, Fine-tune], metric: accuracy}
exploratory:
  - {contrast: [Repeat (null), Self (balanced)], metric: accuracy}
  - {contrast: [Jitter, Self (balanced)], metric: accuracy}
