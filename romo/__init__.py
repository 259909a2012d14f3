"""romo: labeling and solving of raw optical motion capture (RoMo, Pan et al. 2024)."""

__version__ = "0.1.0"
