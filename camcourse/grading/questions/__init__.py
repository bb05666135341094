"""The graded questions, one module per exercise notebook (importing registers them)."""

# In the exercises' order, not the alphabet's: registration order is the order of the
# registry, of a combined grades CSV's columns and of ties when an exercise is guessed.
from . import optics, rotation, projection, calibration, sensor, targets, lab  # noqa: F401, I001

__all__ = ["optics", "rotation", "projection", "calibration", "sensor", "targets", "lab"]
