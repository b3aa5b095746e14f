# Conda environment for `snakemake --sdm conda`: the same pins as envs/requirements.txt (a test
# keeps the two lists equal), then segfly itself: the last pip entry installs the checkout of the workflow
# that runs (editable; snakemake copies this file, so the path comes from $SEGFLY_SOURCE, not a relative
# path). open3d needs libusb-1.0 (conda-forge: libusb).
name: segfly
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
      - -e ${SEGFLY_SOURCE}  # the workflow's own package (set by workflow/rules/common.smk)
