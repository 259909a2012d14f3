import numpy as np
import pytest

from romo.bodies import default_template
from romo.synth.motion import Motion
from romo.synth.takes import make_take
from romo.train.batches import sample_frames
from romo.train.split import is_held_out, split


@pytest.mark.shared_data
def test_split_is_whole_takes_and_stable(shared_data):
    bandai = sorted((shared_data / "motion" / "bandai1").glob("*.bvh"))
    hands = sorted((shared_data / "motion" / "manipnet_hands").glob("*.bvh"))
    train, held = split(bandai + hands)
    assert len(train) + len(held) == len(bandai) + len(hands) and not set(train) & set(held)
    assert 0.1 < len(held) / (len(train) + len(held)) < 0.3
    assert any("_old_" in p.name for p in held) and not any("_old_" in p.name for p in train)
    assert sum(p.name.startswith("teapot3") for p in held) == 2  # both hands of a held-out take
    with pytest.raises(ValueError, match="neither a Bandai"):
        is_held_out("walk.bvh")


def test_sample_frames():
    t = default_template()
    rot = np.tile(np.eye(3, dtype=np.float32), (50, 52, 1, 1))
    take = make_take(t, Motion(rot, np.zeros((50, 3), np.float32), 120.0), "clean", seed=0, sample_actor=False)
    b = sample_frames(take, t.layout.parts, 8, np.random.default_rng(0))
    assert b.points.shape == (8, 73, 3) and b.mask.all()
    np.testing.assert_allclose(b.points.mean(1), 0, atol=1e-5)  # centred
    assert np.bincount(b.parts.ravel()).tolist() == [8 * 53, 8 * 10, 8 * 10]
    assert sorted(b.labels[0]) == list(range(73))
    np.testing.assert_allclose(b.root_rot, np.broadcast_to(np.eye(3), (8, 3, 3)), atol=1e-6)
