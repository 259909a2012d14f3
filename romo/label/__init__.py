"""Labeling: align -> segment -> per-part features and Sinkhorn confidences -> tracklets -> labels.

The networks live in romo.nets; this package holds the pipeline around them
(pipeline.py), the tracklet stage with its frame-rate rule (tracklets.py) and
checkpoint loading (model.py). No trained default model ships yet; the
alignment stage is wired in (an optional AlignmentNet), the segmentation stage
and the per-part nets are not: label_take runs one labeling network over
whole clouds.
"""
from romo.label.tracklets import TrackletConfig, tracklets_of

__all__ = ["TrackletConfig", "tracklets_of"]
