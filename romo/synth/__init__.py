"""Synthetic mocap: real motion on a template, markers by skinning, corruption
that follows real capture statistics."""
