"""The PyBullet world of the cell, its ground truth and its renderings."""
