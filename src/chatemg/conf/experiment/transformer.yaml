# @package _global_
# The transformer classifier's own study (issue 48 item 4; design: conf/designs/transformer.yaml,
# exploratory): is its gain ChatEMG's, or any extra windows'? CIIL session adaptation, every
# subject (21), scored on the query rep of each subject's first later trial (as
# experiment=confirm_session), Self (balanced), Fine-tune, ChatEMG, jitter, persistence and the
# null augmentation (Repeat), seeds 0, 1, 2 of every cell (the transformer's own training is a
# seeded draw, so every cell's seeds replicate). Generators, their budget and windows as
# experiment=confirm's (a store shared with confirm reuses its CIIL generators and windows).
# 10 epochs at most per recording: at 30 a recording took ~40 s on a shared core, 18 runs x 21
# recordings ~4 hours; at 10, ~13 s, and reports/transformer (seed 0, then seeds 1 and 2 joined,
# one worker beside experiment=headroom) ran in ~85 min:
#   chatemg-bench experiment=transformer
defaults:
  - confirm_session
  - _self_

budget:
  transformer_epochs: 10

report:
  out: reports/transformer
  design: transformer

hydra:
  sweeper:
    params:
      seed: 0,1,2
      +cell: synthetic_chatemg,synthetic_jitter,synthetic_persistence,synthetic_repeat,finetune,self_balanced
      classifier: transformer
