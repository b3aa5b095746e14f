# The Brighton Beach survey (../shared/data/brighton_beach: 18 DJI Phantom 3 images with EXIF GPS and
# DJI XMP, and OpenDroneMap's dense cloud of the same flight) through DJI ingest, SfM and dense MVS,
# compared with OpenDroneMap's cloud. Run on top of the default config:
#   snakemake -j2 all --configfile config/brighton.yaml
scenes: config/brighton_scenes.tsv
reconstruction:
  modalities: [rgb]
  sfm:
    # The XMP has no RTK fix, so start: auto begins from COLMAP's incremental mapping fitted to the GPS
    # and adjusts with consumer-GNSS position priors (3 m): the report.md of the SfM says so.
    # The focal stays fixed at the camera table's (FC300S: 3.61 mm on a 6.17 mm wide sensor): a free focal
    # drifts on nadir blocks with metres-loose priors; a gate that misses frees it once (reconstruction.heal).
    rgb: {neighbours: 8, min_footprint_overlap: 0.2}
  # 4000x2250 frames matched at half size; 4 stereo partners of 7 px windows (default 2, 5 px) fill the lawn
  # and asphalt at the flight's edges, which the defaults leave bare
  # (docs/decisions/0030-brighton-mvs-four-partners-seven-pixel-windows.md).
  mvs: {scale: 0.5, stereo_neighbours: 4, block_size: 7, consistency_neighbours: 8}
  reference:
    brighton: {cloud: ../shared/data/brighton_beach/model.laz}
# Reference labels from the classified cloud of the same flight (ODMSemantic3D, CC BY-SA 4.0; see the README
# beside it): ASPRS 2/3/6, no CRS in its header, local coordinates of UTM 15N less an offset; placed on our own
# reconstruction by ICP from there. Its renders are the scene's manual labels: the annotation list's are
# lifted onto our reconstruction and rendered, the other frames' are held out and scored (results/brighton/held_out).
semantic:
  clouds:
    brighton:
      path: ../shared/data/brighton_beach/classified/brighton_small.laz
      crs: EPSG:32615
      offset: [576704.5, 5188169.3, 0.0]
      classes: {2: dirt, 3: vegetation, 6: building}
      manual_labels: true
