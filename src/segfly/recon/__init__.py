"""Step 1, the 3D reconstruction (paper 3.1): features and matches (``features``), COLMAP SfM with the survey's
pose priors (``sfm``), dense MVS on the CPU (``mvs_cpu``, ``mvs_settings``, ``dense``), the quality gates and
what a missed gate retries (``gates``, ``healing``), imported reconstructions (``imports``) and the comparison
with a reference cloud (``compare``)."""
