"""modal_core: a letter's own motion basis, glyph → outline → mesh → FEM → basis → drive.

Pure numpy/scipy/triangle/shapely/fonttools; never imports bpy or torch.
"""
from .errors import FontError, ModalCoreError, OutlineError
from .geometry.glyph import load_glyph
from .geometry.outline import CanvasTransform, Outline, filled_region

__all__ = ["CanvasTransform", "FontError", "ModalCoreError", "Outline", "OutlineError",
           "filled_region", "load_glyph"]
