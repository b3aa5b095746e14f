# Conda environment of the Firefly rules (`snakemake --sdm conda`): envs/segfly.yaml plus the pins of
# envs/firefly.txt (a test keeps them equal). Swap torch for a CUDA build on a GPU cluster.
name: segfly-firefly
channels:
  - conda-forge
  - nodefaults
dependencies:
  - python=3.11
  - pip
  - libusb
  - pip:
      - numpy==2.4.6
      - pandas==3.1.2
      - pyarrow==26.0.1
      - scipy==1.17.1
      - numba==0.68.1
      - llvmlite==0.50.0
      - opencv-python-headless==5.1.0.95
      - open3d-cpu==0.20.0
      - pycolmap==4.2.1
      - laspy==2.7.0
      - lazrs==0.8.2
      - pyproj==3.7.2
      - pyyaml==6.0.4
      - jsonschema==4.26.0
      - matplotlib==3.11.2
      - pillow==13.0.0
      - torch==2.13.0
      - filelock==4.5.2
      - fsspec==2026.9.0
      - jinja2==3.1.6
      - markupsafe==3.0.4
      - mpmath==1.3.0
      - networkx==3.6.1
      - sympy==1.14.0
      - typing-extensions==4.16.0
      - -e ${SEGFLY_SOURCE}  # the workflow's own package (set by workflow/rules/common.smk)
