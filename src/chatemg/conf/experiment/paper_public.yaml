# @package _global_
# The paper's configuration on public data (issue 36 item 1): Myo Armband condition
# adaptation, 8 subjects, prompts 150 -> 256, the paper's unregularised LDA (lda_svd) beside
# shrinkage LDA and RF, methods Self, Self (balanced), Fine-tune, ChatEMG, jitter and
# persistence, under both window protocols: window.single_intent=true, the paper as released
# (training and query windows cut from single-intent runs, as the authors' dataset class
# does), and false, every window labelled by its last step. A dose of synthetic windows per
# intent, 50 / 200 / 1000 (the paper's), each a variant with tables and headline rows of its
# own, so the report shows where the gain flattens. Generators, budget and threads are
# experiment=public's (a store shared with that sweep reuses its generators, and its windows
# at 50). Windows are made once per (recording, count) and reused by every classifier and
# both protocols (the prompts do not depend on the protocol).
# Cut to fit about two hours on 2 CPU cores: one intent-inferral recording per subject
# (sampling 1000 windows per intent for 8 recordings is ~24 000 windows at ~5.5 windows/s
# a worker); seed 0. The transformer classifier trains up to 30 epochs on every window, so at
# 1000 per intent (~3 100 windows) one recording costs ~8 minutes of a worker: it runs at 50
# per intent only, joined into the same sweep from the same commit:
#   chatemg-bench experiment=paper_public
#   CHATEMG_JOIN_SWEEP=<its sweep id> chatemg-bench experiment=paper_public \
#     classifier=transformer n_synthetic=50
# (reports/paper joined the transformer for Self, Self (balanced), ChatEMG and persistence only,
# +cell=synthetic_chatemg,self_balanced,self,synthetic_persistence: 8 jobs of ~9 min a worker,
# the time left; the main sweep and that join took 119 min together on 2 cores)
defaults:
  - public

scenario:
  spec:
    max_infer_per_subject: 1
report:
  out: reports/paper

hydra:
  sweeper:
    params:
      n_synthetic: 1000,200,50
      window.single_intent: false,true
      +cell: synthetic_chatemg,synthetic_jitter,synthetic_persistence,finetune,self,self_balanced
      classifier: lda_svd,lda,rf
      scenario: condition
