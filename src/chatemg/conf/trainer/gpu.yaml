# One GPU for Lightning training and generator sampling.
accelerator: gpu
devices: 1
strategy: auto
threads: ${oc.env:SLURM_CPUS_PER_TASK,null}  # a SLURM job: the CPUs it was given
