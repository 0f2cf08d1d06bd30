"""ShapeGrasp: visuo-haptic shape completion and grasping as distributed services."""

__version__ = "0.1.0"
