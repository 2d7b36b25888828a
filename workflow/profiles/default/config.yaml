# Local runs: every core of this machine, keep going past a failed sequence.
cores: 2
keep-going: true
printshellcmds: true
rerun-triggers: [mtime, params, input, code]
