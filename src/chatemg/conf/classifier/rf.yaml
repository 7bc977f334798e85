# Random forest on the flattened [-1, 1] window; Fine-tune = the pre-trained forest extended
# with adapt_trees trees grown on the support set.
_target_: chatemg.classifiers.forest.RandomForestIntentClassifier
# the trees: the experiment's (budget.forest_trees), else 100
n_estimators: ${oc.select:budget.forest_trees,100}
adapt_trees: ${oc.select:budget.forest_trees,100}
n_jobs: 1
seed: ${seed}
display:
  label: RF
  order: 30
