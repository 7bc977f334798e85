# @package _global_
# Ablation of experiment=ablation: size = large (6 blocks x 128 wide); every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: size
  value: "large"
generator:
  model:
    name: chatemg
    n_layer: 6
    n_embd: 128
