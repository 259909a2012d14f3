"""Torch networks and differentiable operators (import needs torch)."""
