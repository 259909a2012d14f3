"""Labeling: align -> segment -> per-part features and Sinkhorn confidences -> tracklets -> labels.

The networks live in romo.nets; this package holds what runs around them:
pipeline.py (the stages, frame batch by frame batch: label_take), networks.py (its
network stage: the nets' confidences and features per batch), config.py (LabelConfig, the
settings of both), hands.py (the hand frames the
hand net works in), hand_refit.py (those frames fitted again to the wrist and hand-back
markers a first pass found), turns.py (the guard on the body aligner's turns), rigid.py
(the take-level check of the labels against rigid marker pairs), continuity.py (the
check of each label against its own path through the frames around), sides.py (the
thumb-side test, off by default), adaptation.py (the hand net adapted to each take on a
pass's labels, for the passes after the first),
tracklets.py (the tracklet stage and its frame-rate rule) and model.py (the bundle of
trained networks, its file, and the default model).
docs/labeling.md describes the whole stage.
"""
from romo.labeling.tracklets import TrackletConfig, tracklets_of

__all__ = ["TrackletConfig", "tracklets_of"]
