# Snakemake 9 profile: every job through SLURM, by snakemake-executor-plugin-slurm (pinned in the lock).
#   snakemake --profile profiles/slurm                  # on the cluster's login node, from the project
# Set your cluster's partition and account below (docs/cluster.md). Each rule declares its threads,
# mem_mb and runtime (workflow/rules/*.smk); the values here are only for a rule that declares none.
executor: slurm
jobs: 100                       # scheduler jobs queued or running at once
cores: 4                        # the most CPUs one scheduler job asks for: the runs of a group beyond
                                # this many run in layers, one after another, in the same job
default-resources:
  mem_mb: 1000
  runtime: 15                   # [min]
  # slurm_partition: compute    # your partition (unset: the cluster's default partition)
  # slurm_account: my_project   # your account (unset: the plugin guesses it from sacct, else none)

# Small jobs travel together (Snakemake job groups: the rules' `group:`). One scheduler job machines
# this many runs, or makes this many patterns with their references, so that a sweep of a thousand
# 2-second runs is 50 scheduler jobs, not a thousand (each costs the scheduler's latency and a Python
# start-up with its imports, seconds).
group-components:
  runs: 20
  prepare: 20

# Job status by squeue: works with or without an accounting database (sacct without one waits forever).
# squeue forgets a job MinJobAge (default 300 s) after it ends; the plugin asks every few seconds.
slurm-status-command: squeue
slurm-keep-successful-logs: true   # .snakemake/slurm_logs/: one log per scheduler job, named by its id
latency-wait: 60                # a shared file system may show a job's output late on the login node
rerun-incomplete: true          # a job the scheduler killed (time or memory) leaves output to redo
printshellcmds: true
show-failed-logs: true
