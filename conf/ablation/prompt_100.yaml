# @package _global_
# Ablation of experiment=ablation: prompt = 100 steps of prompt; every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: prompt
  value: "100"
prompt_length: 100
