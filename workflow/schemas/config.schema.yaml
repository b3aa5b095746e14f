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
    type: object
    default: {}
    properties:
      decode_images:
        type: boolean
        default: false
    additionalProperties: false
  synthetic:
    type: object
    description: settings of segfly.synth.SynthConfig; unknown keys are rejected by the generator
    default: {}
    properties:
      size_m: {type: number, exclusiveMinimum: 0}
      margin_m: {type: number, minimum: 0}
      altitudes_m: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 1}
      forward_overlap: {type: number, minimum: 0, exclusiveMaximum: 1}
      side_overlap: {type: number, minimum: 0, exclusiveMaximum: 1}
      speed_mps: {type: number, exclusiveMinimum: 0}
      tilt_deg: {type: number, minimum: 0, maximum: 45}
      rgb_camera: {$ref: "#/$defs/camera"}
      thermal_camera: {$ref: "#/$defs/camera"}
      scenes:
        type: object
        additionalProperties: {type: object}
        default: {}
  previews:
    type: object
    default: {}
    properties:
      frames_per_altitude:
        type: integer
        minimum: 1
        default: 2
    additionalProperties: false
  geometry:
    type: object
    default: {}
    properties:
      source: {type: string, enum: [oracle], default: oracle}
      voxel_m: {type: number, exclusiveMinimum: 0, default: 0.1}
      stride: {type: integer, minimum: 1, default: 3}
      min_views: {type: integer, minimum: 1, default: 5}
    additionalProperties: false
  sources:
    type: object
    default: {}
    properties:
      cell_m: {type: number, exclusiveMinimum: 0, default: 25}
      altitude_m: {type: integer, default: 50}
    additionalProperties: false
  lift:
    type: object
    default: {}
    properties:
      tolerance_m: {type: number, exclusiveMinimum: 0, default: 0.2}
      window: {type: integer, minimum: 1, default: 3}
      fill_k: {type: integer, minimum: 1, default: 8}
      denoise_k: {type: integer, minimum: 1, default: 8}
      class_prior: {type: array, items: {type: string}, default: []}
    additionalProperties: false
  render:
    type: object
    default: {}
    properties:
      rgb: {type: object, default: {}}
      thermal: {type: object, default: {}}
    additionalProperties: false
  evaluation:
    type: object
    default: {}
    properties:
      tradeoff_fractions: {type: array, items: {type: number, exclusiveMinimum: 0, maximum: 1}, default: [0.333, 0.667, 1.0]}
      tradeoff_frames: {type: integer, minimum: 1, default: 20}
    additionalProperties: false
required: [scenes, taxonomy]
additionalProperties: false
$defs:
  camera:
    type: object
    properties:
      width: {type: integer, minimum: 1}
      height: {type: integer, minimum: 1}
      fx: {type: number, exclusiveMinimum: 0}
      fy: {type: number, exclusiveMinimum: 0}
      cx: {type: number}
      cy: {type: number}
      k1: {type: number}
      k2: {type: number}
      p1: {type: number}
      p2: {type: number}
      k3: {type: number}
    required: [width, height, fx, fy, cx, cy]
    additionalProperties: false
