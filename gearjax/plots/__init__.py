"""Figures (matplotlib): one module per subject; functions return or save Figures."""
