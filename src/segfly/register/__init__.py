"""Step 4, RGB-thermal registration through 3D (paper 3.4): ``scene`` writes a scene's registered thermal
poses (segfly.geometry.icp aligns the thermal cloud to the RGB cloud), ``warp`` resamples RGB frames into
their thermal twins (``RGB_aligned``); segfly.evaluate.alignment_scores measures both on synthetic truth."""
