"""hri_env: evaluate, train and deploy speed-modulation policies for a collaborative robot cell."""

__version__ = "0.1.0"
