# @package _global_
# Ablation of experiment=ablation: prompt = 25 steps of a 64-step window (100 of 256 in the
# paper's window); every other setting is the experiment's baseline. The run is tagged
# ablation_knob / ablation_value for the report.
ablation:
  knob: prompt
  value: "25"
prompt_length: 25
