# The same environment as pyproject.toml (python 3.11, the same pins), for conda users:
#   conda env create -f environment.yml && conda activate oymb && pip install -e . --no-deps
# tests/test_packaging.py keeps the two in agreement.
name: oymb
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - "torch==2.13.0"
      - "gymnasium[box2d]==1.4.0"
      - "numpy==2.4.6"
      - "pandas==3.1.2"
      - "matplotlib==3.11.2"
      - "seaborn==0.13.2"
      - "papermill==2.7.0"
      - "ipykernel==7.4.0"
      - "jupyter==1.1.1"
      - "tqdm==4.70.1"
      - "ray==2.60.1"
      - "scipy==1.17.1"
      - "pyarrow==27.0.0"
      - "pillow==13.0.0"
      - "python-dateutil==2.9.0.post0"
      - "pytest==9.2.0"
      - "pytest-xdist==3.9.0"
      - "hypothesis==6.173.2"
      - "ruff==0.17.7"
      - "stable-baselines3==2.9.2"
      - "sb3-contrib==2.9.2"
      - "rl_zoo3==2.9.2"
      - "gymnasium-robotics==1.4.2"
      - "mujoco==3.11.0"
      - "pyyaml==6.0.4"
