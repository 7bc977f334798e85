# Where Lightning trains (generators, transformer classifier). threads: torch intra-op
# threads (null = torch's default; in a SLURM job, the CPUs it was given); set it to cores /
# parallel jobs under a parallel launcher.
accelerator: cpu
devices: 1
strategy: auto
threads: ${oc.env:SLURM_CPUS_PER_TASK,null}
