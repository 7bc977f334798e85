# The paper's LDA: scikit-learn's default svd solver, no shrinkage. At its worst when a training
# set holds about as many windows as the 2048 features (Fine-tune's pool, support + synthetic).
# Fine-tune = mean-adaptive LDA, as classifier=lda.
_target_: chatemg.classifiers.linear.LDAClassifier
shrinkage: null
mean_weight: 1.0
seed: ${seed}
display:
  label: LDA (SVD)
  order: 20
