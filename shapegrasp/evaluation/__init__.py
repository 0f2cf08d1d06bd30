"""How good a shape or a run is: shape metrics and the bench tables."""
