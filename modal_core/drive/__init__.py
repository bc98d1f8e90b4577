"""Drive → frames: the periodic drive, the presets that need no model, the drive on a timeline."""
