"""Simulation: the pybullet world, the JACO-style arm and hand, the RGB-D camera, the object library and the dataset renderer."""
