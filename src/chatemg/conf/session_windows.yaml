# The synthetic windows per intent chatemg-adapt generates unless told (--n-synthetic N, 0 for
# none, or --paper-windows for the paper's 1000), per classifier, read off the decided study
# named here (chatemg.report.window_count; docs/method.md section 11): 0 (Self (balanced)) unless
# its primary pooled verdict for that classifier is "helps", then the study's count; `why` is the
# line chatemg-adapt prints. tests/test_window_count.py recomputes both from the report and fails
# when they no longer follow it.
report: reports/confirm/report.json  # experiment=confirm, 50 windows per intent, 39 subjects
per_classifier:
  lda: 0
  lda_features: 50
  rf: 0
why:
  lda: "0 windows per intent: ChatEMG - Self (balanced) hurts, -5.6 [-7.9, -3.4] points over 39 subjects (pooled, reports/confirm)"
  lda_features: "50 windows per intent: ChatEMG - Self (balanced) helps, +5.9 [+3.4, +8.9] points over 39 subjects (pooled, reports/confirm)"
  rf: "0 windows per intent: ChatEMG - Self (balanced) equivalent, +0.0 [-0.2, +0.3] points over 39 subjects (pooled, reports/confirm)"
# a classifier the study did not measure (lda_svd, lda_cv, transformer, or a lab's own): the
# paper's count
unmeasured: 1000
