$schema: "https://json-schema.org/draft/2020-12/schema"
description: segfly workflow configuration (config/config.yaml)
type: object
properties:
  scenes:
    type: string
    description: path of the scene sheet (TSV)
    default: config/scenes.tsv
  taxonomy:
    type: string
    description: path of the class taxonomy (YAML)
    default: config/taxonomy.yaml
  ingest:
    description: survey validation (segfly.inputs.survey) before the frame manifest
    type: object
    default: {}
    properties:
      decode_images:
        description: 'false: check each image''s header (size, format); true: decode every image fully (slow at scale)'
        type: boolean
        default: false
      cameras:
        description: >-
          DJI cameras over the shipped camera table (src/segfly/inputs/dji/cameras.yaml, the same form): EXIF Model ->
          rgb | thermal -> {name, sensor_mm: [w, h] and pixels: [w, h], or pixel_um; focal_mm}
        type: object
        default: {}
        additionalProperties:
          type: object
          description: one camera model's cameras
          properties:
            rgb: {$ref: "#/$defs/dji_camera"}
            thermal: {$ref: "#/$defs/dji_camera"}
          additionalProperties: false
    additionalProperties: false
  synthetic:
    type: object
    description: >-
      fields of segfly.synth.SynthConfig (left out: its defaults), less seed and thermal, which come from
      the scene sheet; scenes holds per-scene overrides of the same fields
    default: {}
    properties:
      scenes:
        type: object
        description: per synthetic scene of the sheet, the fields that differ from the ones below
        default: {}
        additionalProperties:
          type: object
          properties: &synth_fields  # the fields, stated once: merged (<<) into synthetic below
            size_m: {type: number, exclusiveMinimum: 0, maximum: 20000, description: side of the square world (m)}
            margin_m: {type: [number, "null"], minimum: 0, description: 'ground beyond the flown area (null: enough)'}
            altitudes_m: {type: array, items: {type: number, exclusiveMinimum: 0, maximum: 5000}, minItems: 1,
                          description: 'flight altitudes above the ground (m), one flight each'}
            forward_overlap: {type: number, minimum: 0, exclusiveMaximum: 1,
                              description: image overlap along a flight line (share of the footprint)}
            side_overlap: {type: number, minimum: 0, exclusiveMaximum: 1,
                           description: image overlap between neighbouring flight lines}
            speed_mps: {type: number, exclusiveMinimum: 0, description: ground speed (sets the time between frames)}
            tilt_deg: {type: number, minimum: 0, maximum: 45,
                       description: forward tilt of the cameras from nadir (degrees)}
            attitude_jitter_deg: {type: number, minimum: 0,
                                  description: 'true attitude wobble per frame (std, degrees)'}
            rgb_camera: {$ref: "#/$defs/camera"}
            thermal_camera: {$ref: "#/$defs/camera"}
            rgb_pose_noise_m: {type: number, minimum: 0, description: recorded RGB position noise (std)}
            rgb_pose_noise_deg: {type: number, minimum: 0, description: 'recorded RGB attitude noise (std, degrees)'}
            gnss: {type: string, enum: [rtk, consumer], description: 'recorded poses of an RTK drone, or one without'}
            gnss_bias_m: {type: number, minimum: 0, description: 'consumer: drifting position bias (std per axis)'}
            gnss_drift_s: {type: number, exclusiveMinimum: 0, description: 'consumer: the bias changes over this time'}
            gnss_jitter_m: {type: number, minimum: 0, description: 'consumer: per-frame position noise (std)'}
            heading_error_deg: {type: number, minimum: 0, description: 'consumer: drifting heading error (std)'}
            thermal_time_offset_s: {type: number, description: the thermal camera fires this much after the RGB one}
            thermal_lever_arm_m: {type: array, items: {type: number}, minItems: 3, maxItems: 3,
                                  description: 'thermal camera offset from the RGB one (m, camera axes)'}
            thermal_boresight_deg: {type: array, items: {type: number}, minItems: 3, maxItems: 3,
                                    description: 'thermal camera rotation from the RGB one (degrees, three axes)'}
            thermal_pose_noise_m: {type: number, minimum: 0, description: recorded thermal position noise (std)}
            thermal_pose_noise_deg: {type: number, minimum: 0,
                                     description: 'recorded thermal attitude noise (std, degrees)'}
            jpeg_quality: {type: integer, minimum: 1, maximum: 100, description: JPEG quality of the RGB images}
            origin_wgs84: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: lat lon height}
            dji_model: {type: string,
                        description: 'a scene of format dji: the RGB-T camera model whose EXIF it is written with (camera table)'}
            dji_dewarp: {type: boolean, description: 'a scene of format dji: its photos hold DJI''s DewarpData'}
          additionalProperties: false
      <<: *synth_fields
    additionalProperties: false
  previews:
    description: the preview panels of each scene (results/<scene>/previews/)
    type: object
    default: {}
    properties:
      frames_per_altitude:
        description: sample frames per modality and altitude in the preview panels
        type: integer
        minimum: 1
        default: 2
    additionalProperties: false
  geometry:
    type: object
    default: {}
    description: where the point cloud and refined RGB poses that lifting and rendering use come from
    properties:
      source: {type: string, enum: [reconstruction, oracle, import], default: reconstruction,
               description: 'reconstruction: SfM and dense MVS; oracle: the synthetic truth; import: its section'}
      compare_oracle: {type: boolean, default: true, description: synthetic scenes also score oracle geometry}
      oracle:
        description: synthetic scenes' oracle cloud (segfly.evaluate.oracle), fused from the true depth as MVS fusion does
        type: object
        default: {}
        properties:
          voxel_m: {type: number, exclusiveMinimum: 0, default: 0.1,
                    description: voxel size the back-projected true depth is averaged into (m)}
          stride: {type: integer, minimum: 1, default: 3,
                   description: every stride-th pixel (both axes) of every RGB frame is back-projected}
          min_views: {type: integer, minimum: 1, default: 5, description: a voxel seen by fewer frames is dropped}
        additionalProperties: false
    additionalProperties: false
  reconstruction:
    description: 'SfM with the recorded poses as priors (pycolmap), then dense MVS'
    type: object
    default: {}
    properties:
      dense: {type: string, enum: [cpu, colmap], default: cpu,
              description: 'cpu: our rectified-SGBM multi-view stereo; colmap: patch-match stereo (pycolmap with CUDA)'}
      modalities: {type: array, items: {enum: [rgb, thermal]}, default: [rgb, thermal],
                   description: the modalities reconstructed (thermal is needed for registration)}
      sfm:
        type: object
        default: {}
        description: per modality, fields of segfly.recon.sfm.SfmSettings
        properties:
          rgb: {$ref: "#/$defs/sfm", default: {}}
          thermal: {$ref: "#/$defs/sfm",
                    default: {peak_threshold: 0.001, rounds: 3}}
        additionalProperties: false
      gates:
        type: object
        default: {}
        description: quality gates before labels (segfly.recon.gates.GateSettings); a failing scene stops, figures named
        properties:
          max_reprojection_error_px: {type: number, exclusiveMinimum: 0, default: 1.0, description: mean, pixels}
          min_triangulated_share:
            type: number
            minimum: 0
            maximum: 1
            default: 0.1
            description: share of each registered frame's features that observe a 3D point (mean)
          min_registered_share: {type: number, minimum: 0, maximum: 1, default: 0.8, description: frames registered}
          max_pose_residual_m:
            type: number
            exclusiveMinimum: 0
            default: 5.0
            description: refined camera centres from the recorded (median) after a similarity fit
          min_cloud_coverage:
            type: number
            minimum: 0
            maximum: 1
            default: 0.8
            description: share of the cells in the camera centres' hull holding dense points
          coverage_cell_m: {type: number, exclusiveMinimum: 0, default: 2.0, description: min_cloud_coverage's cell}
        additionalProperties: false
      heal:
        type: boolean
        default: true
        description: >-
          a stage that misses its gate runs once more with what segfly can change (segfly.recon.healing: the focal
          freed, more features, full-size stereo, more stereo partners); the better attempt stands, both reported
      accept_poor:
        type: boolean
        default: false
        description: make labels from a geometry that failed its gates anyway (the dataset manifest marks its frames)
      mvs:
        type: object
        default: {}
        description: fields of segfly.recon.mvs_cpu.MvsSettings for every modality; rgb, thermal, fields for one over them
        properties:
          <<: &mvs_fields
            stereo_neighbours: {type: integer, minimum: 1, description: pairs matched per reference view}
            consistency_neighbours: {type: integer, minimum: 1, description: views a depth is checked against}
            min_consistent: {type: integer, minimum: 0, description: of which this many must agree}
            depth_tolerance: {type: number, exclusiveMinimum: 0,
                              description: relative depth agreement (between pairs and across views)}
            min_angle_deg: {type: number, exclusiveMinimum: 0,
                            description: neighbours below this triangulation angle are down-weighted (degrees)}
            scale: {type: number, exclusiveMinimum: 0, maximum: 1,
                    description: 'image scale for matching (0.5: 4x faster, coarser depth)'}
            block_size: {type: integer, minimum: 1, description: SGBM matching window (pixels)}
            max_disparities: {type: integer, minimum: 16, multipleOf: 16,
                              description: 'SGBM search range cap (pixels, a multiple of 16)'}
            fusion_stride: {type: integer, minimum: 1, description: every n-th depth pixel enters fusion}
            voxel_m: {type: number, exclusiveMinimum: 0, description: voxel size of the fused cloud (m)}
            min_views: {type: integer, minimum: 1, description: a voxel needs depths from this many views}
            reference_overlap: {type: number, exclusiveMinimum: 0, maximum: 1,
                                description: 'depth maps of the views thinned to this footprint overlap along the
                                  flight (1: every view); each still matched with its partners among all views'}
          rgb: {type: object, description: the RGB MVS's own fields, properties: *mvs_fields, additionalProperties: false}
          thermal: {type: object, description: the thermal MVS's own fields, properties: *mvs_fields,
                    additionalProperties: false}
        additionalProperties: false
      reference:
        type: object
        default: {}
        description: per scene, another tool's dense cloud of the same flight to compare ours with
        additionalProperties:
          type: object
          required: [cloud]
          properties:
            cloud: {type: string, description: 'PLY, LAS or LAZ, in any metric frame (moved onto ours by ICP)'}
          additionalProperties: false
      import:
        type: object
        default: {}
        description: per scene, an existing reconstruction (geometry.source import)
        additionalProperties:
          type: object
          required: [poses]
          properties:
            cloud: {type: string, description: 'dense cloud: PLY, LAS or LAZ; left out, a COLMAP model is densified'}
            poses: {type: string, description: COLMAP model folder, or CSV with frame_id,qw,qx,qy,qz,tx,ty,tz}
            voxel_m: {type: number, exclusiveMinimum: 0, default: 0.1,
                      description: voxel size a densified COLMAP model is fused into (m)}
          additionalProperties: false
    additionalProperties: false
  registration:
    description: RGB-thermal registration (paper 3.4) of thermal scenes whose thermal frames are reconstructed
    type: object
    default: {}
    properties:
      enabled: {type: boolean, default: true, description: 'false: no RGB-thermal registration and no RGB_aligned'}
      icp: {$ref: "#/$defs/icp", default: {}}
      warp: {type: string, enum: [box, depth], default: depth,
             description: 'RGB_aligned: per pixel through the rendered depth (measured better), or the paper''s box'}
      evaluation_frames: {type: integer, minimum: 1, default: 10,
                          description: 'synthetic scenes, thermal frames per altitude scored against the truth'}
      check_frames: {type: integer, minimum: 0, default: 2, description: of which this many are drawn as check images}
      feature_check:
        description: 'every registered scene, real ones too: checkpoints matched between RGB_aligned and thermal
          (segfly.register.feature_check.FeatureCheckSettings)'
        type: object
        default: {}
        properties:
          sigma_px: {type: number, exclusiveMinimum: 0, description: Gaussian smoothing before the gradient (px)}
          template_px: {type: integer, minimum: 5, description: the matched square's side (thermal px)}
          search_px: {type: integer, minimum: 2, description: 'largest offset looked for, each way (px)'}
          cell_px: {type: integer, minimum: 8, description: one checkpoint per cell of this side at most (px)}
          min_corner: {type: number, minimum: 0, maximum: 1,
                       description: 'a checkpoint''s corner strength, of the frame''s strongest'}
          min_ncc: {type: number, minimum: -1, maximum: 1, description: the correlation a match needs}
          cross_check_px: {type: number, exclusiveMinimum: 0,
                           description: matching back from the RGB side returns within this (px)}
          min_valid: {type: number, minimum: 0, maximum: 1,
                      description: share of the search window RGB_aligned covers}
        additionalProperties: false
      warp_sweep:
        description: the warps over thermal lenses and tilts (segfly.evaluate.warp_sweep.SweepSettings)
        type: object
        default: {}
        properties:
          k1: {type: array, items: {type: number}, minItems: 1, default: [-0.05, -0.15, -0.30],
               description: the thermal lens' k1 of each case (its other coefficients the synthetic camera's)}
          tilt_deg: {type: array, items: {type: number, minimum: 0, maximum: 45}, minItems: 1, default: [0, 10, 20],
                     description: the flight's tilt off nadir of each case}
          size_m: {type: number, exclusiveMinimum: 0, default: 40, description: each case's synthetic scene}
          altitude_m: {type: integer, minimum: 5, default: 30, description: its one flight altitude}
          frames: {type: integer, minimum: 1, default: 8, description: thermal frames scored per case}
          seed: {type: integer, default: 5, description: the synthetic world of every case}
        additionalProperties: false
    additionalProperties: false
  firefly:
    type: object
    default: {}
    description: the Firefly baseline (segfly.firefly); off unless enabled. Fields of FireflyConfig.
    properties:
      enabled: {type: boolean, default: false,
                description: 'build Firefly''s tables in `all` (needs the PyTorch extra; a GPU for real training)'}
      encoder: {type: string, enum: [dinov3_vitb16, standin, tiny], default: dinov3_vitb16,
                description: 'dinov3_vitb16: the paper''s DINOv3 ViT-B/16; standin: a small ViT pretrained here
                  (segfly.firefly.standin, encoder_checkpoint names its encoder.pt); tiny: a small random ViT (tests)'}
      encoder_checkpoint: {type: [string, "null"], default: null,
                           description: 'DINOv3 weights file (null: torch.hub''s cache); never downloaded'}
      image_size: {type: array, items: {type: integer, minimum: 16, multipleOf: 16}, minItems: 2, maxItems: 2,
                   default: [448, 592], description: 'training input (height, width), multiples of 16'}
      thermal_train_split: {type: string, enum: [train, val, test], default: train,
                            description: the split whose RGB-T scenes train the thermal stages}
      fusion: {type: boolean, default: false, description: also train and evaluate the RGB-thermal fusion head}
      thermal_test_altitude: {type: [string, "null"], default: null,
                              description: 'where the thermal training split is the test split: the altitude
                                folder (e.g. 40m) held out of training, the only one validation and test use'}
      cache_inputs: {type: boolean, default: false,
                     description: keep the training inputs in memory after their first read (small runs)}
      evaluation_frames: {type: [integer, "null"], minimum: 1, default: null,
                          description: 'test frames per table row (null: all)'}
      rgb_regimes: {type: array, items: {enum: [manual, pseudo]}, default: [manual, pseudo],
                    description: 'RGB training labels compared (the paper''s Table 5): manual, pseudo'}
      thermal_regimes: {type: array, items: {enum: [scratch, pretrained, adapted]},
                        default: [scratch, pretrained, adapted],
                        description: 'thermal training regimes compared (the paper''s Table 6)'}
      train: &firefly_train
        type: object
        default: {}
        description: fields of segfly.firefly.train.TrainSettings
        properties:
          epochs: {type: integer, minimum: 1, description: training epochs}
          batch_size: {type: integer, minimum: 1, description: frames per step}
          lr: {type: number, exclusiveMinimum: 0, description: AdamW learning rate}
          betas: {type: array, items: {type: number}, minItems: 2, maxItems: 2, description: AdamW betas}
          weight_decay: {type: number, minimum: 0, description: AdamW weight decay}
          amp: {type: boolean, description: fp16 mixed precision where a CUDA device is used}
          max_steps_per_epoch: {type: [integer, "null"], minimum: 1,
                                description: 'stop an epoch after this many steps (smoke runs; null: the whole epoch)'}
          workers: {type: integer, minimum: 0, description: data loader worker processes}
          seed: {type: integer, description: seed of the initialisation and the batch order}
          device: {type: string, description: 'auto (CUDA when available), cpu, cuda, cuda:N'}
          label_confidence: {type: string, enum: ["off", weight, threshold],
                             description: 'use the labels'' confidence maps: weight the Dice by it, or drop pixels
                               below min_confidence (off: as they are)'}
          min_confidence: {type: number, minimum: 0, maximum: 1, description: the threshold of label_confidence}
          stage_epochs: {type: object, additionalProperties: {type: integer, minimum: 1},
                         description: 'epochs of single stages (rgb, adapt, thermal, fusion) where not `epochs`'}
          frozen_features: {type: boolean, description: 'encode what passes through the frozen encoder alone once
                              per stage and keep it in memory (small runs), not at every step'}
        additionalProperties: false
      pretrain: &firefly_pretrain
        type: object
        default: {}
        description: fields of segfly.firefly.standin.PretrainSettings (the stand-in encoder of the cpu runs)
        properties:
          embed_dim: {type: integer, minimum: 16, description: channels}
          depth: {type: integer, minimum: 1, description: transformer blocks}
          num_heads: {type: integer, minimum: 1, description: attention heads}
          patch_size: {type: integer, minimum: 2, description: patch side (px)}
          image_size: {type: array, items: {type: integer, minimum: 16}, minItems: 2, maxItems: 2,
                       description: 'pretraining input (height, width)'}
          epochs: {type: integer, minimum: 1, description: pretraining epochs}
          batch_size: {type: integer, minimum: 1, description: images per step}
          lr: {type: number, exclusiveMinimum: 0, description: AdamW peak learning rate (cosine schedule)}
          weight_decay: {type: number, minimum: 0, description: AdamW weight decay}
          mask_ratio: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, description: share of masked tokens}
          mask_block: {type: integer, minimum: 1, description: masked squares of this many tokens a side}
          visible_weight: {type: number, minimum: 0, description: weight of the visible patches' reconstruction}
          seed: {type: integer, description: seed of the initialisation, masks and batch order}
        additionalProperties: false
      cpu:
        type: object
        default: {}
        description: what `snakemake firefly_cpu` changes (a stand-in encoder, every regime on a CPU, per seed)
        properties:
          seeds: {type: array, items: {type: integer}, minItems: 1, default: [0, 1],
                  description: one run (cpu-seed<N>) per seed; the tables give their mean and spread}
          encoder: {type: string, enum: [dinov3_vitb16, standin, tiny], default: standin,
                    description: 'the cpu run''s encoder'}
          encoder_checkpoint: {type: [string, "null"], description: 'the stand-in''s encoder.pt'}
          image_size: {type: array, items: {type: integer, minimum: 16, multipleOf: 16}, minItems: 2, maxItems: 2,
                       description: 'the cpu run''s input (height, width)'}
          thermal_train_split: {type: string, enum: [train, val, test], description: 'the cpu run''s thermal split'}
          thermal_test_altitude: {type: [string, "null"], description: the altitude held out of thermal training}
          fusion: {type: boolean, description: train and evaluate the fusion head too}
          evaluation_frames: {type: [integer, "null"], minimum: 1, description: test frames per table row}
          cache_inputs: {type: boolean, description: keep the training inputs in memory}
          pretrain: *firefly_pretrain
          train: *firefly_train
        additionalProperties: false
      smoke:
        type: object
        default: {}
        description: what `snakemake firefly_smoke` changes (a tiny random ViT, a few CPU steps)
        properties:
          encoder: {type: string, enum: [dinov3_vitb16, standin, tiny], default: tiny,
                    description: 'the smoke run''s encoder'}
          image_size: {type: array, items: {type: integer, minimum: 16, multipleOf: 16}, default: [96, 128],
                       description: 'the smoke run''s input (height, width)'}
          thermal_train_split: {type: string, enum: [train, val, test], default: test,
                                description: 'the smoke run''s thermal training split'}
          evaluation_frames: {type: [integer, "null"], minimum: 1, default: 8,
                              description: 'the smoke run''s test frames per table row'}
          train: *firefly_train
        additionalProperties: false
    additionalProperties: false
  sources:
    description: 'source selection (paper 3.3), the frames a person labels'
    type: object
    default: {}
    properties:
      cell_m: {type: number, exclusiveMinimum: 0, default: 25,
               description: side of the ground cells; per cell the frame nearest its centre (m)}
      altitude_m: {type: integer, default: 50, description: the altitude the sources are chosen from (m)}
      cells_over: {type: string, enum: [flown, cloud], default: cloud,
                   description: 'cloud: cells over the cloud''s footprint; flown: between the outer camera centres'}
    additionalProperties: false
  lift:
    description: 2D -> 3D lifting of the manual labels (segfly.labels.lift.LiftSettings)
    type: object
    default: {}
    properties:
      tolerance_m: {type: number, exclusiveMinimum: 0, default: 0.2,
                    description: z-buffer visibility depth tolerance (m)}
      window: {type: integer, minimum: 1, default: 3, description: z-buffer visibility window (pixels)}
      fill_k: {type: integer, minimum: 1, default: 8, description: IDW kNN for points without votes}
      denoise_k: {type: integer, minimum: 1, default: 8, description: 'second, majority kNN pass'}
      visibility: {type: string, enum: [auto, correspondences, zbuffer], default: zbuffer,
                   description: 'which views vote: zbuffer, auto (correspondences where recorded) or correspondences'}
      class_prior:
        description: occufly, scene or a non-empty list of class names (the vote tie-break, segfly.labels.lift.class_prior)
        oneOf:
          - {type: string, enum: [occufly, scene]}
          - {type: array, items: {type: string}, minItems: 1}
        default: occufly
    additionalProperties: false
  semantic:
    type: object
    default: {}
    description: where a scene's semantic cloud comes from (lifting, or a classified cloud; segfly.labels.classified)
    properties:
      source: {type: string, enum: [lifting, cloud], default: lifting,
               description: 'lifting: the manual labels lifted; cloud: the scene''s classified cloud (clouds)'}
      classes:
        type: object
        description: class code of the cloud -> taxonomy class name (codes left out -> unlabeled)
        additionalProperties: {type: string}
        default: {2: dirt, 3: vegetation, 4: vegetation, 5: tree, 6: building, 9: water, 11: road, 14: cable,
                  15: cable_tower}
      clouds:
        type: object
        default: {}
        description: per scene, its classified cloud (fields of segfly.labels.classified.CloudSource, and manual_labels)
        additionalProperties:
          type: object
          oneOf: [{required: [path]}, {required: [scene]}]
          description: 'path: a classified cloud file, or scene: another scene of the sheet whose semantic cloud it is'
          properties:
            path: {type: string, description: LAS/LAZ with a classification, or PLY with a label property}
            scene: {type: string,
                    description: 'another scene of the sheet (an RGB flight of the same site) whose semantic cloud labels this one'}
            crs: {type: [string, "null"],
                  description: "e.g. EPSG:32615; left out: the LAS header's; world: the survey's frame"}
            offset: {type: array, items: {type: number}, minItems: 3, maxItems: 3, description: added before the CRS}
            classes: {type: object, additionalProperties: {type: string}, description: this cloud's code table}
            min_overlap: {type: number, minimum: 0, maximum: 1, description: footprint overlap with the survey cloud}
            footprint_cell_m: {type: number, exclusiveMinimum: 0,
                               description: cell of the footprints min_overlap compares (m)}
            icp: {$ref: "#/$defs/icp"}
            manual_labels: {type: boolean, description: its renders into the RGB frames are the manual labels}
          additionalProperties: false
    additionalProperties: false
  render:
    description: 3D -> 2D rendering per modality (segfly.render.semantic.RenderSettings)
    type: object
    default: {}
    properties:
      rgb: {$ref: "#/$defs/render", default: {}}
      thermal: {$ref: "#/$defs/render", default: {}}
    additionalProperties: false
  confidence:
    description: per-pixel confidence maps of the pseudo labels (segfly.render.confidence.model)
    type: object
    default: {}
    properties:
      table: {type: string, default: config/confidence.yaml, description: the fitted model per modality}
      fit_frames: {type: integer, minimum: 1, default: 24, description: frames per scene and modality for a refit}
      fit_pixels: {type: integer, minimum: 100, default: 4000, description: labelled pixels sampled per frame}
    additionalProperties: false
  evaluation:
    description: the evaluation tables of each scene against held-out truth
    type: object
    default: {}
    properties:
      tradeoff_fractions: {type: array, items: {type: number, exclusiveMinimum: 0, maximum: 1},
                           default: [0.333, 0.667, 1.0],
                           description: shares of the source frames kept (the annotation trade-off)}
      tradeoff_frames: {type: integer, minimum: 1, default: 20,
                        description: RGB target frames rendered per trade-off point}
      ablation_scales: {type: array, items: {type: number, minimum: 1}, minItems: 1, default: [1],
                        description: 'multiples of the frames'' pixels the rendering ablation (Table 4) runs at in
                          the evaluation (all)'}
      ablation_target_scales: {type: array, items: {type: number, minimum: 1}, minItems: 1, default: [1, 4],
                               description: 'the same for the rendering_ablation target (outside all)'}
      ablation_frames: {type: [integer, "null"], minimum: 1, default: 12,
                        description: 'source views of the rendering ablation (null: all)'}
    additionalProperties: false
  publish:
    type: object
    default: {}
    description: 'the Hub-ready copy of the dataset (`snakemake -j2 publish`, results/publish; not in all): Parquet
      shards with the images, the card, croissant.json'
    properties:
      name: {type: string, pattern: "^[A-Za-z0-9][A-Za-z0-9._-]*$", default: segfly-dataset,
             description: the dataset's name in croissant.json}
    additionalProperties: false
  selfcheck:
    type: object
    default: {}
    description: leave-one-source-out self-check per lifted scene (fields of segfly.render.confidence.selfcheck.SelfcheckSettings)
    properties:
      enabled: {type: boolean, default: true, description: run it for every scene whose cloud is lifted}
      max_sources:
        type: [integer, "null"]
        minimum: 2
        default: 30
        description: held-out sources, evenly spread over the annotation list (null - all of them)
      resamples: {type: integer, minimum: 100, default: 2000, description: bootstrap resamples of the frames}
      confidence: {type: number, exclusiveMinimum: 0, exclusiveMaximum: 1, default: 0.95,
                   description: two-sided level of the interval}
      seed: {type: integer, default: 0, description: of the bootstrap's resampling}
    additionalProperties: false
required: [scenes, taxonomy]
additionalProperties: false
$defs:
  icp:
    type: object
    description: fields of segfly.geometry.icp.IcpSettings
    properties:
      voxels_m: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 1,
                 description: 'voxel sizes, coarse to fine; each level starts from the last (m)'}
      distance_factor: {type: number, exclusiveMinimum: 0,
                        description: correspondences within this factor times the voxel}
      max_iterations: {type: integer, minimum: 1, description: ICP iterations per level}
      min_fitness: {type: number, minimum: 0, maximum: 1,
                    description: share of thermal points with an RGB partner at the finest level}
      max_rmse_m: {type: number, exclusiveMinimum: 0, description: inlier RMSE at the finest level (m)}
      max_translation_m: {type: number, exclusiveMinimum: 0, description: a larger shift is divergence (m)}
      max_rotation_deg: {type: number, exclusiveMinimum: 0, description: a larger rotation is divergence (degrees)}
      max_scale_change: {type: number, minimum: 0, description: a larger scale change is divergence (share)}
      scale: {type: boolean, description: 'a similarity at the finest level (removes the thermal SfM''s scale error)'}
      scale_samples: {type: integer, minimum: 100, description: thermal points the similarity fit uses}
    additionalProperties: false
  render:
    type: object
    description: >-
      fields of segfly.render.semantic.RenderSettings, in pixels; left out, window and splat radius are the
      paper's scaled to the frame's width, max_fill_px 1/8 of the width, final k 25 (RGB) / 15 (thermal)
      (RenderSettings.for_modality)
    properties:
      occlusion: {type: boolean,
                  description: 'stage 2: drop a pixel when another class within the window is nearer by more than tau'}
      occlusion_window: {type: integer, minimum: 1, description: occlusion window side (pixels)}
      tau_m: {type: number, exclusiveMinimum: 0, description: occlusion depth margin (m)}
      splat: {type: boolean, description: 'stage 3: draw each pixel as a disk, back to front'}
      splat_radius: {type: integer, minimum: 0, description: splat disk radius (pixels)}
      fill: {type: boolean, description: 'stage 4: depth-guided kNN fill, then a kNN majority'}
      fill_k: {type: integer, minimum: 1, description: labelled neighbours of the depth-guided fill}
      final_k: {type: integer, minimum: 1, description: neighbours of the final kNN majority}
      max_fill_px: {type: integer, minimum: 1,
                    description: 'pixels farther than this from a labelled one stay unlabelled (outside the scene);
                      left out, 1/8 of the frame width; not applied to classified-cloud reference renders'}
    additionalProperties: false
  sfm:
    type: object
    description: fields of segfly.recon.sfm.SfmSettings (one modality's structure from motion)
    properties:
      max_features: {type: [integer, "null"], minimum: 100,
                     description: 'SIFT keypoints per image (matching cost grows with its square); left out or null:
                       2700 a megapixel of the image SIFT sees (at most 3200 px), from 2000 to 8192'}
      peak_threshold: {type: number, exclusiveMinimum: 0,
                       description: "SIFT contrast threshold in COLMAP's units (lower for flat thermal frames)"}
      neighbours: {type: integer, minimum: 1, description: 'image pairs per frame, its nearest footprints'}
      cross_check: {type: boolean,
                    description: "COLMAP's mutual-nearest test of the matches before their geometric verification"}
      min_footprint_overlap: {type: number, minimum: 0, maximum: 1,
                              description: pair only footprints overlapping by this share of their width}
      prior_position_std_m:
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
        description: position prior std (m); null follows survey.yaml pose_accuracy (RTK cm, GNSS m; none stated 3 m)
      refine_distortion: {type: boolean, description: bundle adjustment refines the distortion}
      refine_focal: {type: [boolean, "null"], default: null,
                     description: 'bundle adjustment refines the focal length; null: only a focal no calibration
                       backs (cameras.yaml refine_focal: true, the DJI ingest''s 35 mm equivalent)'}
      rounds: {type: integer, minimum: 1, description: triangulate -> bundle-adjust rounds}
      ba_iterations: {type: integer, minimum: 1, description: solver iterations per bundle adjustment}
      min_observations: {type: integer, minimum: 1, description: a frame with fewer 3D observations failed to register}
      start:
        type: string
        enum: [auto, recorded, incremental]
        default: auto
        description: triangulate from the recorded poses, or incremental mapping first; auto picks by pose_accuracy
      recorded_max_position_m:
        type: number
        minimum: 0
        default: 0.3
        description: 'start auto: recorded when the stated position accuracy is within this (m)'
      recorded_max_attitude_deg:
        type: number
        minimum: 0
        default: 0.5
        description: 'start auto: and the stated attitude accuracy within this (degrees)'
      switch_error_px:
        type: number
        exclusiveMinimum: 0
        default: 1.0
        description: >-
          start auto: the last round's triangulation from the recorded poses above this mean reprojection
          error (px) switches to incremental mapping
      switch_triangulated_share:
        type: number
        minimum: 0
        maximum: 1
        default: 0.1
        description: 'start auto: or one triangulating less than this share of the features'
    additionalProperties: false
  dji_camera:
    type: object
    description: one DJI camera of the camera table (segfly.inputs.dji.cameras)
    properties:
      name: {type: string, description: what the camera is called}
      sensor_mm: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 2, maxItems: 2,
                  description: the active sensor's width and height (mm)}
      pixels: {type: array, items: {type: integer, minimum: 1}, minItems: 2, maxItems: 2,
               description: its full-resolution image's width and height (the sensor's aspect)}
      pixel_um: {type: number, exclusiveMinimum: 0,
                 description: 'instead: the size of an image pixel on the sensor (uncropped thermal cores)'}
      focal_mm: {type: number, exclusiveMinimum: 0, description: 'the fixed lens (left out: EXIF FocalLength)'}
    additionalProperties: false
  camera:
    type: object
    description: pinhole intrinsics and OpenCV's five distortion terms (the camera model of src/segfly/base/camera.py)
    properties:
      width: {type: integer, minimum: 1, description: image width (pixels)}
      height: {type: integer, minimum: 1, description: image height (pixels)}
      fx: {type: number, exclusiveMinimum: 0, description: focal length along x (pixels)}
      fy: {type: number, exclusiveMinimum: 0, description: focal length along y (pixels)}
      cx: {type: number, description: principal point x (pixels)}
      cy: {type: number, description: principal point y (pixels)}
      k1: {type: number, description: 'radial distortion (OpenCV''s k1)'}
      k2: {type: number, description: 'radial distortion (OpenCV''s k2)'}
      p1: {type: number, description: 'tangential distortion (OpenCV''s p1)'}
      p2: {type: number, description: 'tangential distortion (OpenCV''s p2)'}
      k3: {type: number, description: 'radial distortion (OpenCV''s k3)'}
    required: [width, height, fx, fy, cx, cy]
    additionalProperties: false
