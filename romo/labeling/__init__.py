"""Labeling: align -> segment -> per-part features and Sinkhorn confidences -> tracklets -> labels.

The networks live in romo.nets; this package holds what runs around them:
pipeline.py (the stages, frame batch by frame batch), hands.py (the hand frames the
hand net works in), tracklets.py (the tracklet stage and its frame-rate rule) and
model.py (the bundle of trained networks, its file, and the default model).
docs/labeling.md describes the whole stage.
"""
from romo.labeling.tracklets import TrackletConfig, tracklets_of

__all__ = ["TrackletConfig", "tracklets_of"]
