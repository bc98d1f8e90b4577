"""A text of several glyphs as one modal title: which characters draw which ink, one basis per
glyph (a repeated glyph solved once, an unchanged one not again, the others side by side in
solver processes), and the selectors and the stagger that carry one drive through them."""
from .glyphs import MAX_GLYPHS, GlyphCluster, ModeCache, glyph_clusters, splines_by_cluster
from .stagger import STAGGER_DIRECTIONS, stagger_offsets

__all__ = ["MAX_GLYPHS", "STAGGER_DIRECTIONS", "GlyphCluster", "ModeCache", "glyph_clusters",
           "splines_by_cluster", "stagger_offsets"]
