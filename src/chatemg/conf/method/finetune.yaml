# Pre-train on the fold's generator-training recordings, then adapt on the support set.
name: finetune
class: chatemg.bench.methods.FineTuneMethod
display:
  label: Fine-tune
  order: 30
  colour: C1
