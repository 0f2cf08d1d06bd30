"""ShapeGrasp: visuo-haptic shape completion and grasping as distributed services."""

from pathlib import Path

from shapegrasp.platform.numerics import pin_cpu_kernels

pin_cpu_kernels()

__version__ = "0.1.0"
ASSETS = Path(__file__).resolve().parent / "assets"
"""the object meshes and hand descriptions that ship with the package"""
