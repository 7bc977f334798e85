# @package _global_
# Ablation of experiment=ablation: reference = jitter (jitter augmentation instead of a generator); every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
defaults:
  - override /generator: jitter
ablation:
  knob: reference
  value: "jitter"
