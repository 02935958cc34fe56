"""Mesh physics: geometry -> tooth profile -> stiffness (GMS), tolerances -> deviations -> excitation."""
