"""Evaluation: label metrics (F1, accuracy) and tracklet quality."""
