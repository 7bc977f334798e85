# @package _global_
# The transformer classifier's own study (issue 48 item 4; design: conf/designs/transformer.yaml,
# exploratory): is its gain ChatEMG's, or any extra windows'? CIIL session adaptation, every
# subject (21), scored on the query rep of each subject's first later trial (as
# experiment=confirm_session), Self (balanced), Fine-tune, ChatEMG, jitter, persistence and the
# null augmentation (Repeat), seeds 0, 1, 2 of every cell (the transformer's own training is a
# seeded draw, so every cell's seeds replicate). Generators, budget and windows as
# experiment=confirm's (a store shared with confirm reuses its CIIL generators and windows);
# 30 epochs at most per recording. Not yet run at this size: its wall time is to be measured.
#   chatemg-bench experiment=transformer
defaults:
  - confirm_session
  - _self_

report:
  out: reports/transformer
  design: transformer

hydra:
  sweeper:
    params:
      seed: 0,1,2
      +cell: synthetic_chatemg,synthetic_jitter,synthetic_persistence,synthetic_repeat,finetune,self_balanced
      classifier: transformer
