"""Float arrays reach the kernels however numpy made them: an unpickled array (what
multiprocessing and joblib hand back) carries an equal dtype that is another object,
and an array in the other byte order is read through a native copy."""
import pickle

import numpy as np
import pytest

from romo import kernels


def _variants(x):
    """x, its pickled round trip and its byte-swapped copy (same values)."""
    return [x, pickle.loads(pickle.dumps(x)), x.astype(x.dtype.newbyteorder())]


def _calls(rng, dtype):
    pts = rng.normal(size=(3, 12, 3)).astype(dtype)
    feats = rng.normal(size=(3, 12, 8)).astype(dtype)
    scores = rng.normal(size=(3, 12, 5)).astype(dtype)
    rot = np.tile(np.eye(3, dtype=dtype), (2, 4, 1, 1))
    trans = rng.normal(size=(2, 3)).astype(dtype)
    offsets = rng.normal(size=(4, 3)).astype(dtype)
    parents = np.array([-1, 0, 1, 1])
    conf = rng.dirichlet(np.ones(6), 20).astype(np.float32)
    ids = rng.integers(-1, 4, 20)
    return [
        (lambda p: kernels.knn_positions(p, 4), pts),
        (lambda f: kernels.knn_features(f, 4), feats),
        (lambda s: kernels.sinkhorn_log(s, 0.5, 10), scores),
        (lambda r: kernels.forward_kinematics(r, trans, offsets, parents), rot),
        (lambda p: kernels.kabsch(p[0], p[1]), pts),
        (lambda c: kernels.tracklet_score_sums(ids, c, 1.0, 4), conf),
    ]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_unpickled_and_byte_swapped_arrays_give_the_same_results(rng, dtype):
    def arrays(result):
        return result if isinstance(result, tuple) else (result,)

    for call, x in _calls(rng, dtype):
        first, *others = [arrays(call(v)) for v in _variants(x)]
        for other in others:
            for a, b in zip(first, other, strict=True):
                assert a.dtype == b.dtype and a.dtype.isnative
                np.testing.assert_array_equal(a, b)


def test_other_float_sizes_are_still_refused(rng):
    x = rng.normal(size=(2, 6, 3))
    for dtype in (np.float16, np.longdouble):
        if np.dtype(dtype).itemsize in (4, 8):
            continue  # a platform whose long double is a double
        with pytest.raises(ValueError, match="expected a float32 or float64 array"):
            kernels.knn_positions(x.astype(dtype), 3)
