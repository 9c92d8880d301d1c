"""What is written to disk and read back verified: the run store, checkpoints, saved agents,
provenance, and the per-episode loggers (TensorBoard, W&B)."""
