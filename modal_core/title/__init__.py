"""A text of several glyphs as one modal title: which characters draw which ink, one basis per
glyph (a repeated glyph solved once), and the stagger that carries one drive through them."""
from .glyphs import MAX_GLYPHS, GlyphCluster, glyph_clusters, glyph_curves, splines_by_cluster
from .stagger import STAGGER_DIRECTIONS, stagger_offsets

__all__ = ["MAX_GLYPHS", "STAGGER_DIRECTIONS", "GlyphCluster", "glyph_clusters", "glyph_curves",
           "splines_by_cluster", "stagger_offsets"]
