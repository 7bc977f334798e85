# Generator training with Lightning's DDP on CPU (gloo), one process per device: the
# engine a cluster job scales out with (accelerator: gpu, devices: N on a GPU node).
# ddp_spawn starts the workers itself, so it runs inside Hydra jobs and sweeps unchanged;
# each worker gets `threads` torch threads. Sampling and classifiers stay in the main process.
accelerator: cpu
devices: 2
strategy: ddp_spawn
threads: 1
