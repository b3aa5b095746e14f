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
      how a synthetic scene is written: survey (segfly's format, the default) or dji (a DJI RGB-T drone's
      folder of _W/_T JPEG pairs, synthetic.dji_model, in resources/dji/<scene>, its truth beside it in
      resources/dji/<scene>_truth, ingested by ingest_dji as a real DJI folder is)
    default: ""
  seed:
    type: string
    pattern: "^[0-9]*$"
    description: generator seed (synthetic scenes)
    default: "0"
  split:
    type: string
    enum: [train, val, test]
    description: the dataset split the scene's frames belong to (the paper splits by scene)
  season:
    type: string
    default: ""
    description: metadata carried into the manifest and the export
  environment:
    type: string
    default: ""
    description: metadata carried into the manifest and the export (urban, rural, coastal, ...)
required: [scene, split]
