# @package _global_
# Ablation of experiment=ablation: reference = self (no synthetic data: the Self baseline); every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
defaults:
  - override /method: self
ablation:
  knob: reference
  value: "self"
