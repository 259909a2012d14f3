"""Training: data splits, on-the-fly batches from synthetic takes (loops and model cards follow)."""
