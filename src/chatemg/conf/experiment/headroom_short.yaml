# @package _global_
# experiment=headroom's second support budget, joined into its sweep with the override
# scenario.support_seconds=1.3 (the override makes it a variant: tables of its own): 64-step
# windows with 38-step prompts (1.3 s of an intent holds no 256-step window), the same cells,
# classifiers and settings.
defaults:
  - headroom
  - _self_

window:
  length: 64
  stride: 4
prompt_length: 38
