# The Snakemake workflow catalog (https://snakemake.github.io/snakemake-workflow-catalog): standardized usage.
usage:
  mandatory-flags:
    desc: |
      Run from the repository root (the top-level Snakefile), with grip installed (scripts/setup.sh: .venv/) or
      with --software-deployment-method conda (envs/grip.yaml). The default config/config.yaml upgrades the
      embedded demo dataset; point --configfile at your own (config/README.md, config/datasets/).
    flags: --cores 2
  software-stack-deployment:
    conda: true
    singularity: false
    singularity+conda: false
  report: true
