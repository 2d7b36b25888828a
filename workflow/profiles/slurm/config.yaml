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
# Each per-sequence stage runs one SLURM job per chunk of sequences (config key `chunk`, default 32: one
# process loads torch, the body model and the object's structures once for the chunk); a chunk job asks for
# its rule's runtime per sequence times its sequences. Lower `chunk` for long sequences, raise it for short ones.
# Training (snakemake train) on a GPU node: set train.device: cuda in the config, then
# set-resources:
#   train_cnet: {slurm_partition: gpu, slurm_extra: "'--gres=gpu:1'", mem_mb: 32000, runtime: 240}
#   train_rnet: {slurm_partition: gpu, slurm_extra: "'--gres=gpu:1'", mem_mb: 32000, runtime: 240}
#   train_anet: {slurm_partition: gpu, slurm_extra: "'--gres=gpu:1'", mem_mb: 16000, runtime: 120}
#   train_variant: {slurm_partition: gpu, slurm_extra: "'--gres=gpu:1'", mem_mb: 32000, runtime: 240}
