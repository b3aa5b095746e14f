"""3D -> 2D: projecting a point cloud into a camera (z-buffer, visibility) and semantic rendering."""
