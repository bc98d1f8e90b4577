"""Glyph → outline → mesh: a font's or Blender's outline, its placement on the canvas, subdivision, the triangle mesh, the medial axis and the named parts."""
