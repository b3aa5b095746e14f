# segfly configuration. Checked against workflow/schemas/config.schema.yaml at start-up, which
# also supplies the defaults of any key left out here.

# The scene sheet: one row per scene (columns in workflow/schemas/scenes.schema.yaml).
scenes: config/scenes.tsv
# Class ids, colours and the SegFly 15-class mapping.
taxonomy: config/taxonomy.yaml

ingest:
  # false: check each image's header (size, format); true: decode every image fully (slow at scale).
  decode_images: false

# The synthetic survey generator (the embedded default data source); keys are those of
# segfly.synth.SynthConfig. `scenes` holds per-scene overrides; the seed and thermal flag come from
# the scene sheet. The generator's own default world is 150 m; 100 m keeps the default build small
# (about 380 frames per scene instead of 760; its time: docs/performance.md).
synthetic:
  size_m: 100
  altitudes_m: [30, 40, 50]
  forward_overlap: 0.8
  side_overlap: 0.7
  speed_mps: 5.0
  rgb_camera: {width: 1000, height: 750, fx: 760.0, fy: 760.0, cx: 501.3, cy: 376.2,
               k1: -0.09, k2: 0.05, p1: 0.0008, p2: -0.0005, k3: -0.01}
  thermal_camera: {width: 640, height: 512, fx: 720.0, fy: 720.0, cx: 322.4, cy: 254.1,
                   k1: -0.24, k2: 0.14, p1: 0.001, p2: 0.0012, k3: -0.04}
  thermal_time_offset_s: 0.3
  scenes:
    synth_rgbt: {tilt_deg: 10}

previews:
  frames_per_altitude: 2   # sample frames per modality and altitude in the preview panels

# Where the point cloud and the refined RGB poses that lifting and rendering use come from.
# reconstruction: SfM + dense MVS below. oracle: the synthetic truth (true depth back-projected into
# voxel_m voxels from every stride-th pixel of every RGB frame, keeping voxels seen by min_views
# frames, as MVS fusion does). import: reconstruction.import. compare_oracle: on synthetic scenes the
# evaluation also lifts and renders with the oracle cloud, side by side.
geometry:
  source: reconstruction
  compare_oracle: true
  oracle: {voxel_m: 0.1, stride: 3, min_views: 5}

# SfM with the recorded poses as priors (pycolmap), then dense MVS: cpu (rectified SGBM pairs,
# cross-view consistency, voxel fusion) or colmap (patch-match stereo; needs pycolmap with CUDA).
# sfm / mvs take the fields of segfly.recon.sfm.SfmSettings / segfly.recon.mvs_cpu.MvsSettings.
reconstruction:
  dense: cpu
  modalities: [rgb, thermal]
  # start: auto (default) triangulates from the recorded poses when survey.yaml states RTK-grade
  # pose_accuracy (and they fit by the last round), else starts from incremental mapping; the position
  # prior follows the stated accuracy (prior_position_std_m: null). The choice is in sparse/report.md.
  sfm:
    rgb: {}
    # Flat, blurred thermal frames need a low SIFT contrast threshold, more features than their size gives
    # (2,000), and a third round. The priors follow survey.yaml: a thermal camera whose frames carry the RGB
    # trigger's position states its own, looser accuracy there (the synthetic RGB-T scenes do).
    thermal: {peak_threshold: 0.001, max_features: 3000, rounds: 3}
  # Quality gates before labels (fields of segfly.recon.gates.GateSettings): a scene whose geometry
  # misses one stops before lifting (thermal: before registration) with the figures named and the
  # setting to try. accept_poor: true makes labels anyway and the dataset manifest marks the frames.
  gates: {}
  accept_poor: false
  # mvs: fields for every modality, and rgb / thermal fields for one over them. The demo matches its RGB pairs
  # at half size: the stereo 8x cheaper (a quarter of the pixels, half the disparities) for labels almost as good
  # and a slightly coarser cloud. Remove the rgb line for the full-size stereo. The thermal cloud only starts the
  # registration's ICP (its finest level fits the SfM's tie points): at half size the registered poses are the
  # same. Half size suits frames of 640x512 and up: smaller thermal frames matched at half size leave a cloud the
  # coverage gate stops (its message names this setting); give such cameras thermal: {scale: 1}.
  # For the same reason the thermal depth maps are made for the views left when each flight line is thinned to
  # a 35 % footprint overlap (reference_overlap; 1: every view, as the RGB ones, whose labels lost a point thinned).
  # The figures: docs/decisions/0011-cpu-mvs-half-size-stereo-built-for-two-cores.md,
  # docs/decisions/0039-mvs-cost-one-blas-thread-no-normals-thinned-thermal-views.md.
  mvs:
    rgb: {scale: 0.5}
    thermal: {scale: 0.5, reference_overlap: 0.35}
  # import: {my_scene: {cloud: odm/model.ply, poses: colmap/sparse/0}}

# RGB-thermal registration (paper 3.4), for thermal scenes whose thermal frames are reconstructed:
# the thermal cloud aligned to the RGB cloud by ICP (icp: fields of segfly.geometry.icp.IcpSettings;
# a similarity at the finest level removes the thermal SfM's scale error), thermal labels rendered with
# the registered poses, and RGB_aligned images by the paper's box warp (box) or per pixel through the
# rendered depth (depth, the default: follows parallax and the rotation between the cameras, and the warp
# sweep measured it better over thermal lenses and tilts: docs/decisions/0019-rgb-aligned-depth-warp.md).
# On synthetic scenes evaluation_frames per altitude are scored, check_frames of them drawn as check images.
# Every registered scene, real ones too, is measured on checkpoints matched between RGB_aligned and thermal
# frames (feature_check: fields of segfly.register.feature_check.FeatureCheckSettings;
# docs/decisions/0038-registration-on-matched-features.md).
# warp_sweep: the warps measured over every thermal k1 with every tilt_deg off nadir, each a size_m synthetic
# scene flown at altitude_m (seed), frames thermal frames scored at true poses (`snakemake -j2 warp_sweep`).
registration:
  enabled: true
  icp: {}
  warp: depth
  evaluation_frames: 10
  check_frames: 2
  feature_check: {}
  warp_sweep: {k1: [-0.05, -0.15, -0.30], tilt_deg: [0, 10, 20], size_m: 40, altitude_m: 30, frames: 8, seed: 5}

# Firefly, the paper's segmentation baseline (needs the PyTorch extra, envs/firefly.txt; a GPU for
# real training). Off in `all` unless enabled; `snakemake -j2 firefly_smoke` trains a tiny random ViT
# for a few CPU steps on the built dataset. encoder_checkpoint: the DINOv3 ViT-B/16 weights file
# (null: torch.hub's cache, ~/.cache/torch/hub/checkpoints/); never downloaded at run time.
firefly:
  enabled: false
  encoder: dinov3_vitb16
  encoder_checkpoint: null
  image_size: [448, 592]          # training input (h, w), multiples of 16
  thermal_train_split: train
  fusion: false
  rgb_regimes: [manual, pseudo]   # the paper's Table 5
  thermal_regimes: [scratch, pretrained, adapted]   # Table 6
  train: {epochs: 40, batch_size: 16, lr: 1.0e-4, betas: [0.9, 0.99], amp: true, workers: 4}
  smoke:
    encoder: tiny
    image_size: [96, 128]
    thermal_train_split: test     # the demo's only RGB-T scene is a test scene
    evaluation_frames: 8
    train: {epochs: 2, batch_size: 4, max_steps_per_epoch: 3, workers: 0, amp: false, device: cpu}
  # `snakemake -j2 firefly_cpu`: every regime on a CPU, at a size that converges in minutes, over two seeds,
  # on a stand-in encoder pretrained here (segfly.firefly.standin; DINOv3's weights are not needed).
  cpu:
    seeds: [0, 1]
    encoder: standin
    encoder_checkpoint: results/firefly/cpu/encoder/encoder.pt
    image_size: [96, 128]
    thermal_train_split: test     # the demo's only RGB-T scene is a test scene: its 40 m frames are held out
    thermal_test_altitude: 40m
    fusion: true
    evaluation_frames: 40         # validation and test frames
    cache_inputs: true
    # 4 px patches: the head predicts per token, and per 8 px token even the right class of each would score 84 %
    # of the demo's test pixels at 96x128 (92 % per 4 px token); the RGB head gets 20 epochs, the others 4.
    # frozen_features: what passes through the frozen encoder alone is encoded once per stage, not every epoch.
    pretrain: {embed_dim: 64, depth: 4, num_heads: 2, patch_size: 4, image_size: [96, 128], epochs: 10}
    train: {epochs: 4, stage_epochs: {rgb: 20}, batch_size: 8, lr: 1.0e-3, workers: 0, amp: false, device: cpu,
            frozen_features: true}

# Source selection (paper 3.3): per cell_m cell, the altitude_m frame nearest the cell centre.
# cells_over: cloud tiles the ground footprint of the cloud (the outer flight lines are chosen too,
# so every point is in view of a labelled frame); flown tiles only the area between the outer
# camera centres (fewer frames to label; the rim beyond them is labelled by kNN from inside).
sources:
  cell_m: 25
  altitude_m: 50
  cells_over: cloud

# 2D -> 3D lifting. visibility, which source views vote for a point: zbuffer (those whose z-buffer holds
# it, tolerance_m, window; measured best on the demo:
# docs/decisions/0013-sources-over-the-cloud-votes-by-zbuffer-occufly-prior.md), auto (the reconstruction's
# correspondences, the views whose depth maps produced it, as the paper; the z-buffer for oracle geometry and
# imported clouds) or correspondences (forced).
# class_prior breaks vote ties, the more frequent class winning: occufly (OccuFly's class frequencies,
# the paper's; config/taxonomy.yaml), scene (the pixel frequencies of the scene's manual labels) or a list
# of class names, earlier classes winning.
lift:
  tolerance_m: 0.2
  window: 3
  fill_k: 8
  denoise_k: 8
  visibility: zbuffer
  class_prior: occufly

# Where a scene's semantic cloud comes from. lifting: the annotation list's manual labels lifted onto
# the reconstruction. cloud: the scene's classified point cloud (clouds.<scene>) placed on the
# reconstruction (CRS to the survey's world frame, then ICP) and rendered as it is, no lifting.
# clouds.<scene>: path (LAS/LAZ classification or PLY label), crs (left out: the LAS header's; world:
# already in the survey's frame), offset (added to local coordinates before the CRS applies), classes
# (its own code table), min_overlap, footprint_cell_m, icp (fields of segfly.geometry.icp.IcpSettings),
# manual_labels: true (with source: lifting) to make its renders the scene's manual labels.
semantic:
  source: lifting
  # ASPRS LAS codes -> taxonomy classes; codes left out become unlabeled (0), named with counts in the log.
  # The taxonomy has no generic ground: ASPRS 2 (ground) becomes dirt.
  classes: {2: dirt, 3: vegetation, 4: vegetation, 5: tree, 6: building, 9: water, 11: road, 14: cable,
            15: cable_tower}
  clouds: {}

# 3D -> 2D rendering per modality: any field of segfly.render.semantic.RenderSettings, in pixels.
# Left out, window and splat radius are the paper's (RGB 9x9, r=3 at 5472 px wide; thermal 5x5,
# r=1 at 640 px) scaled to the frame's width; tau 0.2 m, fill k=5, final k 25 (RGB) / 15 (thermal);
# max_fill_px 1/8 of the width (farther from any label a pixel is outside the scene and stays 0).
# A classified cloud's reference renders (classified_labels) fill no farther than 1% of the width.
render:
  rgb: {}
  thermal: {}

# Per-pixel confidence of the pseudo labels (segfly.render.confidence.model): confidence/<frame_id>.png beside each rendered
# label (8-bit, v / 255). table: the model per modality (refit: `snakemake confidence_fit`, then copy
# results/confidence/confidence.yaml over it); fit_frames / fit_pixels: frames per synthetic scene and modality
# and labelled pixels per frame sampled for that fit.
confidence:
  table: config/confidence.yaml
  fit_frames: 24
  fit_pixels: 4000

evaluation:
  tradeoff_fractions: [0.333, 0.667, 1.0]   # shares of the source frames kept (supplement table)
  tradeoff_frames: 20    # target frames per modality rendered per trade-off point, and RGB ones per resolution
  # The rendering ablation (Table 4) in ablation_frames source views (null: all) at ablation_scales
  # multiples of their pixels (in `all`: 1x; at 1000 px occlusion filtering and splatting barely change
  # a pixel). At 4x (4000 px, near the paper's 5472) the cloud is sparser than the pixels, as in the
  # paper, and each stage shows what it does: its own target, `snakemake -j2 rendering_ablation`
  # (results/<scene>/ablation/ at ablation_target_scales), outside `all` for its cost
  # (docs/decisions/0014-render-fill-final-k-max-fill-and-ablation-scale.md).
  ablation_scales: [1]
  ablation_target_scales: [1, 4]
  ablation_frames: 12

# The Hub-ready copy of the dataset (`snakemake -j2 publish` writes results/publish; not in `all`): Parquet
# shards with the images embedded, the dataset card, id2label.json and croissant.json (segfly.dataset.publish).
publish:
  name: segfly-dataset

# Leave-one-source-out self-check (segfly.render.confidence.selfcheck): per lifted scene, max_sources source frames (spread
# over the list; null: all) each scored against its manual label after lifting the others' labels and
# rendering into it; accuracy / FWmIoU with a percentile bootstrap interval over the held-out frames.
selfcheck:
  enabled: true
  max_sources: 30
  resamples: 2000
  confidence: 0.95
  seed: 0
