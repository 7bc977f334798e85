# @package _global_
# Dose-response (issue 25 item 6): does a better generator buy more downstream accuracy? One
# scenario, CIIL session adaptation, on experiment=public's 8 subjects with every data and
# scoring setting of its session scenario (taken from public by the defaults below, not
# copied: 2 intent-inferral recordings a subject, 50 synthetic windows per intent, quality on
# 20 query windows of 2 recordings, batches of 8, two joblib workers of one torch thread each).
# What varies is the generator: 2 sizes (scaling.size, a name of scaling.sizes) x 3 training
# budgets (budget.generator_train.max_steps 100, 200, 400: 400 is public's budget, where the
# recipe's per-intent CIIL validation losses in benchmarks/generator_sweep.md were still at
# their lowest) x 2 seeds, each model scored downstream with LDA and RF.
# The generator is ChatEMG conditioned on the intent (generator=chatemg_conditioned): ONE
# network per model instead of three, so the 12 models cost a third of the training that
# per-intent networks would (sampling costs the same).
# The control is the balanced Self (no synthetic data, every intent counted equally), one per
# classifier and seed; Hydra's sweeper runs a product, so it also runs under every size and
# budget: 20 of its 24 jobs repeat one of the 4 distinct controls (they train no generator),
# and each (size, steps) table of the report holds its control. 48 jobs: 24 synthetic
# (12 models x 2 classifiers; each model is trained and sampled once, the second job reuses
# it from the store) + 24 controls. Each run carries its size in its overrides
# (scaling.size) and its steps and seed as params (budget.generator_train.max_steps, seed),
# which the report's scaling section reads (chatemg.report.scaling).
# Wall time on 2 CPU cores: 1 h 52 min (sweep 20261218-101119-180527, reports/scaling), but
# it shared the 2 cores with experiment=public's sweep for all but its last minutes, so
# alone it should take about half that; not measured alone.
# The paper-size model is a size of the same experiment, for a GPU:
#   chatemg-bench experiment=scaling trainer=gpu scaling.size=cpu,paper
defaults:
  - public
  - override /scenario: session
  - _self_

scaling:
  size: cpu
  sizes:  # the ChatEMG network's shape per size (generator=chatemg's recipe otherwise)
    small: {n_layer: 2, n_head: 4, n_embd: 32}
    cpu: {n_layer: 4, n_head: 4, n_embd: 64}  # the "chatemg" preset, ~1.0M parameters
    paper: {n_layer: 12, n_head: 8, n_embd: 256}  # the paper's, ~21.5M parameters: a GPU's
generator:
  model:
    n_layer: ${scaling.sizes.${scaling.size}.n_layer}
    n_head: ${scaling.sizes.${scaling.size}.n_head}
    n_embd: ${scaling.sizes.${scaling.size}.n_embd}
report:
  out: reports/scaling

hydra:
  sweeper:
    params:  # merged into public's: its keys first (they vary slowest), then these
      +cell: synthetic_chatemg_conditioned,self_balanced
      classifier: lda,rf
      scenario: session
      budget.generator_train.max_steps: 400,200,100  # the longest trainings start first
      scaling.size: cpu,small
      seed: 0,1
