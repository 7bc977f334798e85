# Jobs of a sweep as SLURM jobs on a CPU partition: slurm.yaml without its GPU request, one CPU
# and 4 GB each (a job's torch threads follow its CPUs: conf/trainer/cpu.yaml). The cluster
# check (benchmarks/cluster_check.sh) runs the smoke sweep with it on a one-node cluster.
# Override any field as in slurm.yaml, e.g. hydra.launcher.partition=cpu
# hydra.launcher.cpus_per_task=4 hydra.launcher.timeout_min=120. See docs/mlflow.md ("On a
# cluster").
defaults:
  - slurm

gpus_per_node: null
cpus_per_task: 1
mem_gb: 4
