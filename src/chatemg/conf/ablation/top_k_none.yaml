# @package _global_
# Ablation of experiment=ablation: top_k = none (the whole vocabulary); every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: top_k
  value: "none"
generator:
  top_k: null
