# One GPU for Lightning training and generator sampling.
accelerator: gpu
devices: 1
strategy: auto
threads: null
