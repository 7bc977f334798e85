# LDA tuned as a lab would (issue 48 item 5): classifier=lda with its shrinkage chosen by
# cross-validation on the support set (scikit-learn's GridSearchCV over 0.01-0.9, 5 stratified
# unshuffled folds) instead of Ledoit-Wolf. Fine-tune = mean-adaptive LDA at the shrinkage the
# support set chose.
_target_: chatemg.classifiers.linear.LDAClassifier
shrinkage: cv
mean_weight: 1.0
seed: ${seed}
display:
  label: LDA (CV)
  order: 15
