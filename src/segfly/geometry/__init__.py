"""The kernels every stage shares: point clouds (PLY), neighbour queries, the tile index, the z-buffer
projection, prefetching, and ICP between two clouds."""
