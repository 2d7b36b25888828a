# SLURM cluster runs: snakemake --profile workflow/profiles/slurm --configfile <your config>
# Every rule becomes one SLURM job (sbatch, through snakemake-executor-plugin-slurm); each rule
# declares threads (-> --cpus-per-task), resources mem_mb (-> --mem) and runtime in minutes
# (-> --time). See docs/cluster.md.
executor: slurm
jobs: 50                            # at most this many jobs queued or running at once
default-resources:
  slurm_partition: debug            # EDIT: your cluster's partition (sinfo -s lists them)
  # slurm_account: my_lab           # EDIT: the account to charge, where your cluster requires one
  # qos: normal                     # EDIT: a QoS, where your cluster uses them (or slurm-qos below)
  mem_mb: 2000                      # rules without their own mem_mb (each grip rule declares one)
  runtime: 30                       # minutes, rules without their own runtime
# Job states come from squeue, which works without slurmdbd accounting; it only sees a job for
# MinJobAge seconds after it ends (scontrol show config | grep MinJobAge), which must be at least
# 3x the wait below. On a cluster with accounting, `slurm-status-command: sacct` is more robust.
slurm-status-command: squeue
slurm-init-seconds-before-status-checks: 8
# slurm-qos: normal                 # EDIT: the QoS for every job
# slurm-logdir: /scratch/$USER/grip-slurm-logs   # default: .snakemake/slurm_logs in the work dir
latency-wait: 60                    # shared file systems show a job's outputs late
keep-going: true                    # one failed sequence does not stop the others
rerun-incomplete: true
printshellcmds: true
rerun-triggers: [mtime, params, input, code]
# Many short sequences: one SLURM job runs the six post-sensor stages of 4 sequences (each a chain
# predict_hands -> refine_hands -> check_physics, compute_metrics, render_preview -> export), instead
# of 6 jobs per sequence. A group job asks for what its widest level needs at once (the 4 sequences'
# predict_hands side by side: 4 CPUs, 4 x 4000 MB) and for the sum of its levels' runtimes. Raise
# group-components for datasets of many short sequences (and lower it for long ones).
groups:
  predict_hands: hands
  refine_hands: hands
  check_physics: hands
  compute_metrics: hands
  render_preview: hands
  export: hands
group-components:
  hands: 4
# Training (snakemake train) on a GPU node: set train.device: cuda in the config, then
# set-resources:
#   train_cnet: {slurm_partition: gpu, slurm_extra: "'--gres=gpu:1'", mem_mb: 32000, runtime: 240}
#   train_rnet: {slurm_partition: gpu, slurm_extra: "'--gres=gpu:1'", mem_mb: 32000, runtime: 240}
#   train_anet: {slurm_partition: gpu, slurm_extra: "'--gres=gpu:1'", mem_mb: 16000, runtime: 120}
#   train_variant: {slurm_partition: gpu, slurm_extra: "'--gres=gpu:1'", mem_mb: 32000, runtime: 240}
