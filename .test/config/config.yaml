# The tiny configuration the workflow tests build (tests/workflow/test_workflow.py make_project copies this folder).
# By hand, from the repository root:  snakemake -n --directory .test   (outputs go under .test/)
# Two synthetic scenes over a 40 m world flown once at 40 m with small cameras: the same code paths as
# config/config.yaml in a few minutes on two cores.
scenes: config/scenes.tsv
taxonomy: config/taxonomy.yaml  # a link to the project's taxonomy

synthetic:
  size_m: 40.0
  altitudes_m: [40]
  rgb_camera: {width: 320, height: 240, fx: 243.0, fy: 243.0, cx: 160.2, cy: 119.6,
               k1: -0.09, k2: 0.05, p1: 0.0008, p2: -0.0005, k3: -0.01}
  thermal_camera: {width: 160, height: 128, fx: 180.0, fy: 180.0, cx: 80.3, cy: 63.8,
                   k1: -0.24, k2: 0.14, p1: 0.001, p2: 0.0012, k3: -0.04}
  scenes:
    tiny_rgbt: {tilt_deg: 10}

sources: {altitude_m: 40, cell_m: 20}
evaluation: {tradeoff_frames: 4, ablation_scales: [1, 2]}

# One altitude over a small world: few views per point. Thermal frames of 160x128 px are too small to
# reconstruct, so the tiny build reconstructs RGB only.
geometry:
  oracle: {min_views: 1}
reconstruction:
  modalities: [rgb]
  mvs: {min_views: 2}
