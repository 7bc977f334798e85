# The synthetic windows per intent chatemg-adapt generates unless told (--n-synthetic N, or
# --paper-windows for the paper's 1000), per classifier: the smallest count whose downstream
# gain (ChatEMG - Self (balanced), Hodges-Lehmann over subjects) is within the report's margin
# of the largest gain in a measured dose of windows, over every setting the sweep measured
# (chatemg.report.window_count). tests/test_window_count.py recomputes these from the report
# named here and fails when they no longer follow it.
report: reports/paper/report.json  # experiment=paper_public, n_synthetic 50, 200, 1000
per_classifier:
  lda: 50
  lda_svd: 1000
  rf: 50
  transformer: 50
# a classifier the dose did not measure (lda_features, or one of a lab's own): the paper's count
unmeasured: 1000
