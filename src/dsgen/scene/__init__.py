"""Scenes: recipes (TOML), procedural generators and mesh import, into one world-space model."""
