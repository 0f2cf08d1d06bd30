"""Geometry that every layer reads: mesh and cloud files, camera files, ray casting."""
