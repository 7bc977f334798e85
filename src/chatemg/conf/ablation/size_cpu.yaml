# @package _global_
# Ablation of experiment=ablation: size = cpu (4 blocks x 64 wide, ~1.0M parameters); every other setting is the
# experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: size
  value: "cpu"
generator:
  model:
    name: chatemg
