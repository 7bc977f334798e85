# @package _global_
# Ablation of experiment=ablation: temperature = 1.0; every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: temperature
  value: "1.0"
generator:
  temperature: 1.0
