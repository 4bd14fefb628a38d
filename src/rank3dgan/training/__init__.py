"""Training: losses, configs and presets, the loop, checkpoints."""
