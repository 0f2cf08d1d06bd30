"""ShapeGrasp: visuo-haptic shape completion and grasping as distributed services."""

from shapegrasp.numerics import pin_cpu_kernels

pin_cpu_kernels()

__version__ = "0.1.0"
