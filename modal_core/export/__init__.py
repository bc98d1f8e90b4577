"""Export a loop for the web and After Effects: Lottie (Bodymovin JSON) and animated or still SVG.

One exporter for Blender (`operators/export.py` hands it the frames Blender plays) and for a
headless pipeline (`python -m modal_core export RESULT.json --lottie out.json --svg out.svg`):
`frames` frames the glyphs in pixels, `lottie` and `svg` write them, `sources` reads them from
a modal curve and its drive or from the backend's result.
"""
from .frames import ExportError, GlyphFrames, Loop, frame_loop
from .lottie import write_lottie
from .svg import write_svg

__all__ = ["ExportError", "GlyphFrames", "Loop", "frame_loop", "write_lottie", "write_svg"]
