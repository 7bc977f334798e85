# @package _global_
# Ablation of experiment=ablation: n_synthetic = 300 windows per intent; every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: n_synthetic
  value: "300"
n_synthetic: 300
