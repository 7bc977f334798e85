# scikit-learn LDA on the flattened [-1, 1] window with Ledoit-Wolf shrinkage (lsqr solver), as
# myoelectric LDA is used; the paper's unregularised svd solver is classifier=lda_svd.
# Fine-tune = mean-adaptive LDA, each pre-training recording centred on its own class means.
_target_: chatemg.classifiers.linear.LDAClassifier
shrinkage: auto
mean_weight: 1.0
seed: ${seed}
display:
  label: LDA
  order: 10
