# @package _global_
# Ablation of experiment=ablation: top_k = 200; every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: top_k
  value: "200"
generator:
  top_k: 200
