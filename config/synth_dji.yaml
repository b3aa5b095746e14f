# One synthetic RGB-T scene built twice: in segfly's survey format (synth_survey) and written as a DJI drone
# would hold it (synth_dji: _W/_T JPEG pairs with EXIF GPS and DJI XMP in resources/dji/,
# the truth beside the folder), which goes through ingest_dji and the real-scene chain like a drone's own
# folder. Both fly without RTK (consumer GNSS noise, RtkFlag 0); the thermal camera fires late as always.
# The truth labels of every frame stand in for the annotator of the DJI scene: the annotation list's are
# lifted, the others are held out and scored (results/mavic/held_out) as evaluate_scene scores the survey.
#   snakemake -j2 results/mavic_survey/evaluation results/mavic/held_out --configfile config/synth_dji.yaml
scenes: config/synth_dji_scenes.tsv
synthetic:
  size_m: 60
  altitudes_m: [40, 50]
  gnss: consumer
  # written as a Zenmuse H20T writes its photos: no DewarpData, the focal from the camera table, R-JPEG thermal
  dji_model: ZH20T
  dji_dewarp: false
sources: {altitude_m: 50}
# The DJI scene is a real one to the workflow: no oracle geometry to compare with.
geometry: {compare_oracle: false}
