"""Test harnesses for cluster schedulers started on localhost (a real single-node SLURM)."""
