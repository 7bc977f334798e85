# The confirmatory study's families (docs/method.md section 11), fixed before its run and read
# by the report of every sweep whose runs carry the tag design=confirm (report.design):
# contrasts are "<row> - <row>" by the rows' display labels, on a metric of the sweep's tables
# (accuracy: every query window; accuracy_pure: the single-intent ones). Each contrast is
# tested on every table of the sweep that holds both rows, and pooled over the tables whose
# recordings are disjoint (one row per classifier, stratified by table).
# the commit that wrote this design down, before the run (docs/method.md section 11); the
# report names it beside its runs' commit
registered: da06bd5afa26f645ce30b1a8c3e24b1da0589e51
kind: confirmatory
classifiers: [lda, lda_features, rf]
# the families with a pooled row per contrast and classifier (the secondary family is per
# classifier and dataset)
pooled: [primary, exploratory]
primary:
  - {contrast: [ChatEMG, Self (balanced)], metric: accuracy}
secondary:
  - {contrast: [ChatEMG, Jitter], metric: accuracy}
  - {contrast: [ChatEMG, Persistence], metric: accuracy}
  - {contrast: [ChatEMG, Fine-tune], metric: accuracy}
  - {contrast: [Oracle (real), Self (balanced)], metric: accuracy}
  - {contrast: [ChatEMG, Self (balanced)], metric: accuracy_pure}
# estimates and unadjusted p-values, no verdict
exploratory:
  - {contrast: [ChatEMG, Repeat (null)], metric: accuracy}
  - {contrast: [Repeat (null), Self (balanced)], metric: accuracy}
  - {contrast: [ChatEMG, Self (balanced)], metric: balanced_accuracy}
# exploratory too: the oracle's headroom and the generator's share of it
headroom: {generator: ChatEMG, bound: Oracle (real), control: Self (balanced)}
