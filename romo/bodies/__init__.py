"""Bodies: the skeleton, the marker layout and the template that joins them.

Shared by the synthetic data, the labeling and the solving. Everything is in
metres, Z up, in the T-pose rest frame (docs/conventions.md).
"""
from romo.bodies.layout import PARTS, MarkerLayout
from romo.bodies.skeleton import Skeleton
from romo.bodies.template import ActorVariation, BodyTemplate

__all__ = ["PARTS", "ActorVariation", "BodyTemplate", "MarkerLayout", "Skeleton", "default_template"]


def default_template() -> BodyTemplate:
    """The built-in template: SMPL-H topology (52 joints) and the 73-marker suit."""
    from romo.bodies.default import build_default_template

    return build_default_template()
