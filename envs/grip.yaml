# Conda environment for clusters that run with --sdm conda (no channel is reachable here;
# local runs use .venv). Pins mirror envs/requirements.txt; tests/test_envs.py keeps them in step.
name: grip
channels: [conda-forge]
dependencies:
  - python=3.11
  - pip
  - pip:
      - torch==2.13.0
      - anny==0.6.2
      - warp-lang==1.19.0
      - smplx==0.1.28
      - roma==1.8.0
      - numpy==2.4.6
      - scipy==1.17.1
      - h5py==3.16.0
      - trimesh==5.2.4
      - pymeshlab==2025.7.post1
      - manifold3d==3.5.4
      - pybullet==3.2.7
      - rtree==1.4.1
      - moderngl==5.13.0
      - glcontext==3.1.0
      - ImageIO==2.38.1
      - imageio-ffmpeg==0.8.1
      - pillow==13.0.0
      - safetensors==0.8.0
      - tqdm==4.70.1
      - matplotlib==3.11.2
      - PyYAML==6.0.4
      - bvhio==1.5.4
      - snakemake==9.27.1
      - snakemake-executor-plugin-slurm==2.8.0
      - snakemake-executor-plugin-slurm-jobstep==0.6.1
      - jsonschema==4.26.0
      - pytest==9.2.0
      - hypothesis==6.173.2
      - ruff==0.17.7
      - snakefmt==2.1.0
      - -e ..
