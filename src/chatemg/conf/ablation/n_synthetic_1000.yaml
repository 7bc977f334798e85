# @package _global_
# Ablation of experiment=ablation: n_synthetic = 1000 windows per intent; every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: n_synthetic
  value: "1000"
n_synthetic: 1000
