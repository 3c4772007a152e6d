# Snakemake 9 profile for a workstation: every job on this machine (job groups are ignored locally).
#   snakemake --profile profiles/local
cores: all                      # every core: the rules are single-threaded, one job per core
rerun-incomplete: true          # a job interrupted (Ctrl-C, a crash) is redone, not trusted
printshellcmds: true
show-failed-logs: true
