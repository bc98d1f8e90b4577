"""FEM → basis: stiffness and mass, the eigensolves, the hierarchical mode basis, where parts join, and the modes carried onto a Bézier outline."""
