# The ChatEMG method: support set + n_synthetic generated windows per intent.
name: synthetic
class: chatemg.bench.methods.SyntheticMethod
takes_generator: true  # its cells pair it with every generator; its rows show the generator
display:
  order: 50
  adds_windows: true  # a draw of windows: compared with every baseline, seeds replicate
