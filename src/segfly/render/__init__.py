"""Step 3, 3D -> 2D (paper 3.3): the semantic render of a cloud into a frame (``semantic``), a scene's frames
(``frames``) and how sure each label is (``confidence``)."""
