# The software every rule runs with, for `snakemake --use-conda` (cluster nodes without
# the package installed). Without --use-conda, rules use the current environment, where
# `pip install -e .` has installed depi.
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - -e ../..
