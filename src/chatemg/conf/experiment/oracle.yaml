# @package _global_
# What any generator could add (issue 36 item 2): experiment=public's settings, data and
# generators, with each intent-inferral recording's query motions cut in two
# (scenario.query=oracle_split): every method is scored on the later part, and the oracle
# trains on the support set plus up to n_synthetic real single-intent windows per intent of
# the earlier part - what a perfect generator of the new context would make. Oracle (real) -
# Self (balanced) is the headroom; ChatEMG and persistence stand beside it on the same test
# windows, and ChatEMG's quality rows gain tstr_real (TSTR's reference: N held-out real
# single-intent windows) on all and on single-intent query windows.
# Myo condition and subject only: a Myo recording has 3 motions after its support motion (1
# held out, 2 scored), while 85 of CIIL's 107 recordings have one, which leaves nothing to
# cut. LDA (shrinkage), the paper's unregularised LDA (lda_svd) and RF; the transformer is left
# out to fit a session (experiment=paper_public runs it). Generators and ChatEMG's windows are
# experiment=public's (same budget, pool, windows and seeds: a store shared with that sweep
# reuses them, CHATEMG_STORE). Seeds: 0 for every cell, then 1 and 2 of the cells whose
# windows are draws (ChatEMG, the oracle) joined into the same sweep, from one commit:
#   chatemg-bench experiment=oracle
#   CHATEMG_JOIN_SWEEP=<its sweep id> chatemg-bench experiment=oracle \
#     +cell=synthetic_chatemg,oracle seed=1,2
defaults:
  - public

scenario:
  query: oracle_split
report:
  out: reports/oracle

hydra:
  sweeper:
    params:
      +cell: synthetic_chatemg,synthetic_persistence,oracle,self_balanced,self
      classifier: lda,lda_svd,rf
      scenario: condition,subject
