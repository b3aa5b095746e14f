"""What every step uses: the camera model and its conventions, coordinates, the taxonomy, atomic file writes,
logs and progress, process pools, the config check, the JIT, safe names, JPEG segments and label metrics."""
