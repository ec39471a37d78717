"""Structure analysis of a flat part list: box fitting, adjacency, symmetry detection, and
training hierarchy synthesis. Never reads a generator's ground truth."""
