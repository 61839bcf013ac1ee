"""Training Deep Shaders (paper Sec. 4.2): the network, its losses, the shard loader and the
trainer with its run folder."""
