"""Labeling: align -> segment -> per-part features and Sinkhorn confidences -> tracklets -> labels.

The networks live in romo.nets; this package holds the pipeline around them.
So far: the tracklet stage and its frame-rate rule (the trained networks follow).
"""
from romo.label.tracklets import TrackletConfig, tracklets_of

__all__ = ["TrackletConfig", "tracklets_of"]
