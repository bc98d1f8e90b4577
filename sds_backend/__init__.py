"""sds_backend: the torch side of the project — a differentiable vector rasterizer and, later, the
score-distillation loop that drives a letter's modes from a text-to-video model.

Kept import-light on purpose: importing the package (or `sds_backend.protocol`) must not import
torch; the modules that need it (`raster`, `bench`) import it themselves.
"""
