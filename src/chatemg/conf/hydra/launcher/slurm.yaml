# Jobs of a sweep as SLURM jobs (hydra-submitit-launcher): one GPU each by default. Point all
# of them at one tracking server (MLFLOW_TRACKING_URI=http://host:5000, database backend) and
# one generator store on a shared file system (CHATEMG_STORE). Every field can be overridden,
# e.g. hydra.launcher.partition=gpu hydra.launcher.timeout_min=240. See docs/mlflow.md ("On a cluster").
defaults:
  - submitit_slurm

partition: ${oc.env:SLURM_PARTITION,null}
account: ${oc.env:SLURM_ACCOUNT,null}
timeout_min: 240
cpus_per_task: 8
gpus_per_node: 1
tasks_per_node: 1
mem_gb: 32
nodes: 1
array_parallelism: 16
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
