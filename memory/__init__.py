"""Memory: the Working Memory and the Perceptual Memory on LevelDB (plyvel)."""
