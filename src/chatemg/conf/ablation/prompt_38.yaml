# @package _global_
# Ablation of experiment=ablation: prompt = 38 steps of a 64-step window (150 of 256 in the
# paper's window); every other setting is the experiment's baseline. The run is tagged
# ablation_knob / ablation_value for the report.
ablation:
  knob: prompt
  value: "38"
prompt_length: 38
