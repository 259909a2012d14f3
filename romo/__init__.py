"""romo: labeling and solving of raw optical motion capture (RoMo, Pan et al. 2024).

romo.label(raw_take) labels a RawTake with the default model; the stages live in
romo.labeling, the networks in romo.nets, the compiled kernels in romo.kernels.
"""

__version__ = "0.1.0"


def label(raw_take, model=None, config=None):
    """Labels a raw take -> LabeledTake (markers (T, N, 3) metres with NaN where unseen, the
    label of every point (-1 ghost), per-point confidences).

    raw_take: a RawTake (points (P, 3) float32 metres, offsets (T + 1,), rate Hz; from a
    padded (T, M, 3) array: RawTake.from_padded), or the path of a C3D file, whose
    points, labeled or not, all go in as one raw cloud (romo.io.c3d.read_c3d; the file
    is only read).
    model: a LabelingModel or the path of one (None: the default model shipped with
    romo); config: a romo.labeling.pipeline.LabelConfig (None: the defaults).

    Warns (UserWarning) when the take has no point, none of its points is labeled, or
    the labels' mean confidence is low, as where the capture is not the model's marker
    suit (romo.labeling.pipeline.labeling_doubt).
    """
    import os
    import warnings

    from romo.labeling.model import LabelingModel, load_model
    from romo.labeling.pipeline import LabelConfig, label_take, labeling_doubt
    from romo.takes import RawTake

    if isinstance(raw_take, (str, os.PathLike)):
        from romo.io.c3d import read_c3d

        raw_take = read_c3d(raw_take).raw_take()
    if not isinstance(raw_take, RawTake):
        raise ValueError(f"raw_take: expected a romo.takes.RawTake or the path of a C3D file, "
                         f"got {type(raw_take).__name__}")
    if model is None or isinstance(model, (str, os.PathLike)):
        model = load_model(model)
    elif not isinstance(model, LabelingModel):
        raise ValueError(f"model: expected a LabelingModel, a path or None, got {type(model).__name__}")
    labeled = label_take(raw_take, model, config or LabelConfig())
    doubt = labeling_doubt(labeled)
    if doubt:
        warnings.warn(doubt, stacklevel=2)
    return labeled
