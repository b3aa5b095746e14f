$schema: "https://json-schema.org/draft/2020-12/schema"
description: one row of the scene sheet (config/scenes.tsv)
type: object
properties:
  scene:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_-]*$"
    description: scene name, used in file names
  survey:
    type: string
    description: >-
      folder of the survey in segfly's input format; empty for synthetic scenes, which are
      generated into resources/surveys/<scene>
    default: ""
  dji:
    type: string
    description: >-
      folder of DJI images (EXIF GPS, DJI XMP) turned into a survey in resources/surveys/<scene>
      by the ingest_dji rule; leave survey empty
    default: ""
  synthetic:
    type: string
    enum: ["", rgb, rgbt]
    description: generate this scene (rgb, or rgbt with a thermal camera); empty for real data
    default: ""
  format:
    type: string
    enum: ["", survey, dji]
    description: >-
      how a synthetic scene is written: survey (segfly's format, the default) or dji (a DJI Mavic 3 Thermal
      folder of _W/_T JPEG pairs in resources/dji/<scene>, its truth beside it in resources/dji/<scene>_truth,
      ingested by ingest_dji as a real DJI folder is)
    default: ""
  seed:
    type: string
    pattern: "^[0-9]*$"
    description: generator seed (synthetic scenes)
    default: "0"
  split:
    type: string
    enum: [train, val, test]
  season:
    type: string
    default: ""
  environment:
    type: string
    default: ""
required: [scene, split]
