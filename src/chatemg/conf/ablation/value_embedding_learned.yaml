# @package _global_
# Ablation of experiment=ablation: value_embedding = learned (smooth: value tables start as
# cosines of the value, the recipe's; learned: random, the reference's); every other setting
# is the experiment's baseline. The run is tagged ablation_knob / ablation_value for the report.
ablation:
  knob: value_embedding
  value: "learned"
generator:
  model:
    value_embedding: learned
