"""Cameras, rigs, rendering, the medoids, the dataset files and the world builder (the room
above :mod:`vehicles.meshes`)."""
