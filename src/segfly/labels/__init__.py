"""Step 2, 2D -> 3D (paper 3.2): which frames a human labels (``select``), lifting their labels into the
cloud by visibility and votes (``lift``), classified clouds as a label source (``classified``), and the
labelling loop's packs (``labelling``)."""
