# scikit-learn LDA on the flattened [-1, 1] window, default svd solver (the paper's);
# shrinkage: null | "auto" | float uses lsqr. Fine-tune = mean-adaptive LDA (see its docstring).
_target_: chatemg.classifiers.linear.LDAClassifier
shrinkage: null
mean_weight: 1.0
seed: ${seed}
