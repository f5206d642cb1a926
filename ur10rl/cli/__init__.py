"""Console entry points: thin ``@hydra.main`` wrappers over the library (one module per command)."""
