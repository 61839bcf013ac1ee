"""On-disk data: EXR buffers, tar shards and the data set manifest (no renderer imports)."""
