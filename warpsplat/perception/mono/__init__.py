"""Monocular depth: transformers depth models, the sparse scale fit, a small Depth-Anything-V2-style model."""
