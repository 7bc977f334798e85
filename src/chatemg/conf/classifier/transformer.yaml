# One 4-head attention block + a 3-layer MLP (the paper's), trained with Lightning; early
# stopping on a validation split of its own training data. Fine-tune = continued training.
_target_: chatemg.classifiers.transformer.TransformerClassifier
d_model: 32
n_heads: 4
max_epochs: ${oc.select:budget.transformer_epochs,100}
adapt_max_epochs: ${oc.select:budget.transformer_adapt_epochs,50}  # Fine-tune's
patience: 5
batch_size: 64
accelerator: ${trainer.accelerator}
devices: ${trainer.devices}
seed: ${seed}
display:
  label: Transformer
  order: 40
