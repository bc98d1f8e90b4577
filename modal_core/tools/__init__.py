"""Tools: the mode gallery and the per-stage benchmark."""
