"""Motion on the template skeleton: retargeting BVH rigs and AMASS poses onto
it, resampling, mirroring, combining body and hands, procedural fingers."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from romo import kernels
from romo.bodies import Skeleton
from romo.io.bvh import BvhMotion
from romo.synth.rotations import MIRROR_X, matrix_to_quat, mirror_rotations, quat_to_matrix, slerp

# Template joint -> source joint. Template joints left out follow their parent.
BANDAI_TO_SMPLH = {
    "pelvis": "Hips", "spine1": "Spine", "spine3": "Chest", "neck": "Neck", "head": "Head",
    **{f"{s}_{t}": f"{b}_{S}" for s, S in (("left", "L"), ("right", "R")) for t, b in (
        ("collar", "Shoulder"), ("shoulder", "UpperArm"), ("elbow", "LowerArm"), ("wrist", "Hand"),
        ("hip", "UpperLeg"), ("knee", "LowerLeg"), ("ankle", "Foot"), ("foot", "Toes"))},
}
# ManipNet hand rig -> the 15 SMPL-H finger joints of one hand (prefix with left_ / right_).
# thumb1 takes THUMB_CMC_AA, the later of the two carpometacarpal joints, whose frame holds both.
MANIPNET_TO_SMPLH_FINGERS = {
    "wrist": "WRIST", "thumb1": "THUMB_CMC_AA", "thumb2": "THUMB_MCP_FE", "thumb3": "THUMB_IP_FE",
    **{f"{f.lower()}{i}": f"{f}_{j}" for f in ("INDEX", "MIDDLE", "RING", "PINKY")
       for i, j in ((1, "MCP"), (2, "PIP_FE"), (3, "DIP_FE"))},
}


def manipnet_map(side: str) -> dict[str, str]:
    """The ManipNet map for one hand ('left' or 'right')."""
    if side not in ("left", "right"):
        raise ValueError(f"side: expected 'left' or 'right', got {side!r}")
    return {f"{side}_{k}": v for k, v in MANIPNET_TO_SMPLH_FINGERS.items()}


@dataclass(frozen=True, eq=False)
class Motion:
    """A motion of a template skeleton.

    Attributes:
        local_rot: (T, K, 3, 3) float32 local rotations.
        root_trans: (T, 3) float32 root translation, metres (root position = root_trans + offsets[0]).
        rate: frames per second.
    """

    local_rot: np.ndarray
    root_trans: np.ndarray
    rate: float

    def __post_init__(self):
        T = len(self.local_rot)
        if self.local_rot.ndim != 4 or self.local_rot.shape[2:] != (3, 3) or self.root_trans.shape != (T, 3):
            raise ValueError(f"Motion: expected (T, K, 3, 3) and (T, 3), got {self.local_rot.shape} and {self.root_trans.shape}")
        if not self.rate > 0:
            raise ValueError(f"Motion: rate must be > 0, got {self.rate}")

    @property
    def n_frames(self) -> int:
        return len(self.local_rot)


def _nearest_mapped_descendants(skeleton: Skeleton, k: int, mapped: set[int]) -> list[int]:
    out, stack = [], list(skeleton.children(k))
    while stack:
        c = stack.pop()
        if c in mapped:
            out.append(c)
        else:
            stack.extend(skeleton.children(c))
    return out


def retarget(source: BvhMotion, skeleton: Skeleton, joint_map: dict[str, str], scale: float | None = None) -> Motion:
    """Retargets a BVH motion onto a skeleton by a joint-name map, with rest-pose alignment.

    Each mapped joint k takes the global rotation G_s(t) A_k of its source joint
    s, where the constant A_k turns the template's rest bone directions onto the
    source's rest directions (Kabsch over several mapped children, Rodrigues
    swing for one, the incoming bone for a leaf). So every template bone between
    two mapped joints points where the source bone points, in every frame.
    Unmapped joints keep their parent's orientation (an unmapped root: the
    identity, at the rest position, as for a hand rig whose fingers alone are
    wanted). A mapped root follows the source root scaled by `scale` (default:
    the ratio of rest root heights).
    """
    for t, s in joint_map.items():
        skeleton.index(t)
        source.index(s)
    K = skeleton.n_joints
    src_of = {skeleton.index(t): source.index(s) for t, s in joint_map.items()}
    mapped = set(src_of)
    J_t = skeleton.rest_joints().astype(np.float64)
    rest = BvhMotion(source.names, source.parents, source.offsets, np.eye(3)[None, None].repeat(len(source.names), 1),
                     source.offsets[None], source.rate, source.channels)
    X_rest = rest.global_transforms()[1][0]
    G_s, X_s = source.global_transforms()

    # Alignments in topological order. A single direction fixes a rotation only
    # up to a twist about it: take the nearest mapped ancestor's alignment and
    # swing it onto the direction, so a source at rest gives pure swings (no
    # spurious twist, which would turn markers about their bones).
    align = {}
    for k in sorted(mapped):
        p = skeleton.parents[k]
        while p >= 0 and p not in mapped:
            p = skeleton.parents[p]
        A_p = align[p] if p >= 0 else np.eye(3)
        desc = _nearest_mapped_descendants(skeleton, k, mapped)
        if desc:
            d_t = J_t[desc] - J_t[k]
            d_s = X_rest[[src_of[c] for c in desc]] - X_rest[src_of[k]]
        elif p >= 0:
            d_t, d_s = (J_t[k] - J_t[p])[None], (X_rest[src_of[k]] - X_rest[src_of[p]])[None]
        else:
            align[k] = np.eye(3)
            continue
        d_t = d_t / np.linalg.norm(d_t, axis=1, keepdims=True)
        d_s = d_s / np.linalg.norm(d_s, axis=1, keepdims=True)
        if len(d_t) > 1:
            align[k] = kernels.kabsch(d_t, d_s)
        else:
            align[k] = kernels.swing_rotation(d_t @ A_p.T, d_s)[0] @ A_p

    T = source.n_frames
    G = np.empty((T, K, 3, 3))
    local = np.empty((T, K, 3, 3))
    for k in range(K):
        p = skeleton.parents[k]
        G[:, k] = G_s[:, src_of[k]] @ align[k] if k in mapped else (G[:, p] if p >= 0 else np.eye(3))
        local[:, k] = G[:, k] if p < 0 else np.swapaxes(G[:, p], 1, 2) @ G[:, k]
    if 0 in mapped:
        root = src_of[0]
        if scale is None:
            scale = float(J_t[0, 2] / X_rest[root, 2]) if X_rest[root, 2] > 0 else 1.0
        root_trans = X_s[:, root] * scale - skeleton.offsets[0]
    else:
        root_trans = np.zeros((T, 3))
    return Motion(_recentre_twists(local, root_trans, skeleton), root_trans.astype(np.float32), source.rate)


def _recentre_twists(local: np.ndarray, root_trans: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """Re-solves copied rotations with the hybrid IK, each twist less its circular mean over the take.

    The rest poses of two rigs agree on bone directions only: the twist of a
    copied rotation about its bone carries an unknown constant (the source rig's
    roll convention). Its mean over the take is the best estimate of that
    constant; joint positions (and so every bone direction) are unchanged.
    """
    K = skeleton.n_joints
    offsets = skeleton.offsets.astype(np.float64)
    _, J = kernels.forward_kinematics(local, root_trans.astype(np.float64), offsets, skeleton.parents)
    cos_sin = np.zeros(local.shape[:2] + (2,))
    cos_sin[..., 0] = 1.0
    for k in range(K):
        ch = skeleton.children(k)
        if len(ch) > 1 or (k == 0 and not ch):
            continue  # several children fix the twist; a lone root has none
        axis = offsets[ch[0]] if ch else offsets[k]
        cs = kernels.twist_swing(np.ascontiguousarray(local[:, k]), axis)[1]
        mean = np.arctan2(cs[:, 1].mean(), cs[:, 0].mean())
        angle = np.arctan2(cs[:, 1], cs[:, 0]) - mean
        cos_sin[:, k] = np.stack([np.cos(angle), np.sin(angle)], -1)
    rot, _ = kernels.inverse_kinematics(J, cos_sin, offsets, skeleton.parents)
    # A leaf's swing shows in no joint position (the IK gives it none): keep the copied swing.
    for k in range(1, K):
        if not skeleton.children(k):
            swing, _ = kernels.twist_swing(np.ascontiguousarray(local[:, k]), offsets[k])
            rot[:, k] = swing @ kernels.twist_rotation(offsets[k], cos_sin[:, k])
    return rot.astype(np.float32)


def resample(motion: Motion, rate: float, speed: float = 1.0) -> Motion:
    """The motion at another frame rate (Hz), played `speed` times faster; slerp for rotations,
    linear for the root."""
    if not (rate > 0 and speed > 0):
        raise ValueError(f"rate and speed must be > 0, got {rate}, {speed}")
    T = motion.n_frames
    duration = (T - 1) / motion.rate / speed
    n = max(1, int(np.floor(duration * rate + 1e-9)) + 1)
    src = np.arange(n) / rate * speed * motion.rate  # fractional source frames
    i0 = np.clip(np.floor(src).astype(int), 0, T - 1)
    i1 = np.minimum(i0 + 1, T - 1)
    frac = (src - i0)
    q = matrix_to_quat(motion.local_rot)
    rot = quat_to_matrix(slerp(q[i0], q[i1], np.broadcast_to(frac[:, None], (n, q.shape[1]))))
    trans = (1 - frac)[:, None] * motion.root_trans[i0] + frac[:, None] * motion.root_trans[i1]
    return Motion(rot.astype(np.float32), trans.astype(np.float32), float(rate))


def mirror(motion: Motion, skeleton: Skeleton) -> Motion:
    """The motion reflected left to right (X -> -X), with left_/right_ joints swapped.

    Assumes a rest pose symmetric about X = 0 (the default template's)."""
    from romo.bodies.template import _mirror_pairs

    pair = _mirror_pairs(skeleton.names)
    order = np.where(pair >= 0, pair, np.arange(skeleton.n_joints))
    rot = mirror_rotations(motion.local_rot[:, order])
    root = (motion.root_trans + skeleton.offsets[0]) @ MIRROR_X - skeleton.offsets[0]
    return Motion(rot.astype(np.float32), root.astype(np.float32), motion.rate)


def finger_joint_indices(skeleton: Skeleton, side: str) -> np.ndarray:
    """Indices of the 15 finger joints of one hand of an SMPL-H skeleton."""
    return np.array([k for k, n in enumerate(skeleton.names) if n.startswith(f"{side}_") and n[-1] in "123"])


def finger_groups(skeleton: Skeleton, side: str) -> list[np.ndarray]:
    """The joint indices of each finger of one hand (five arrays of 3, skeleton order)."""
    idx = finger_joint_indices(skeleton, side)
    names = [skeleton.names[k][:-1] for k in idx]  # "left_index1" -> "left_index"
    return [idx[[j for j, n in enumerate(names) if n == finger]] for finger in dict.fromkeys(names)]


def mix_fingers(motion: Motion, hand: Motion, skeleton: Skeleton, side: str, rng: np.random.Generator) -> Motion:
    """`motion` with each finger of `side` playing `hand`'s rotations of that finger from a
    start frame of its own (resampled to the motion's rate, looped when shorter): finger
    poses that no capture holds as a whole, each finger's own motion a captured one.
    motion, hand: Motions of `skeleton` (local_rot (T, K, 3, 3), any rates); the result has
    motion's frames, rate and root translation (metres)."""
    h = resample(hand, motion.rate)
    rot = motion.local_rot.copy()
    for joints in finger_groups(skeleton, side):
        frames = (int(rng.integers(0, h.n_frames)) + np.arange(motion.n_frames)) % h.n_frames
        rot[:, joints] = h.local_rot[frames][:, joints]
    return Motion(rot, motion.root_trans, motion.rate)


def flex_axis(finger: str, side: str) -> np.ndarray:
    """The unit axis (3,), in the joint's rest frame, that flexes `finger` ("index", ...,
    "thumb") of `side` ("left" or "right") for the default template's flat T-pose hands:
    across the palm (Y, its sign by side) for the four fingers, the thumb's own oblique
    axis for the thumb."""
    s = 1.0 if side == "left" else -1.0
    axis = np.array([0.0, s, 0.0]) if finger != "thumb" else np.array([s * 0.5, s * 0.5, -0.7])
    return axis / np.linalg.norm(axis)


def flex_fingers(motion: Motion, skeleton: Skeleton, side: str, rng: np.random.Generator,
                 max_deg: float) -> Motion:
    """`motion` with every finger joint of `side` flexed by a constant extra angle: one grip
    offset drawn uniformly in [-max_deg, max_deg] for the whole hand plus a joint's own in
    [-max_deg / 2, max_deg / 2] (degrees, positive closes the hand), about that finger's
    flexion axis (flex_axis) after the joint's own rotation. A captured grasp thus holds a
    wider or narrower object than it did, the fingers still moving as captured.
    motion: a Motion of `skeleton` (local_rot (T, K, 3, 3)); the result has its frames,
    rate and root translation (metres)."""
    if not 0 <= max_deg < np.inf:
        raise ValueError(f"flex_fingers: max_deg expected finite degrees >= 0, got {max_deg}")
    rot = motion.local_rot.copy()
    grip = rng.uniform(-max_deg, max_deg)
    for joints in finger_groups(skeleton, side):
        finger = skeleton.names[joints[0]][len(side) + 1:-1]  # "left_index1" -> "index"
        axis = flex_axis(finger, side)
        ang = np.deg2rad(grip + rng.uniform(-max_deg / 2, max_deg / 2, len(joints)))
        offsets = kernels.twist_rotation(axis, np.stack([np.cos(ang), np.sin(ang)], -1))
        rot[:, joints] = rot[:, joints] @ offsets.astype(rot.dtype)
    return Motion(rot, motion.root_trans, motion.rate)


def combine(body: Motion, skeleton: Skeleton, left: Motion | None = None, right: Motion | None = None,
            rng: np.random.Generator | None = None) -> Motion:
    """Body motion with the finger rotations of hand motions (resampled to the body's rate,
    started at a random frame and looped when shorter)."""
    rng = rng or np.random.default_rng()
    rot = body.local_rot.copy()
    for side, hand in (("left", left), ("right", right)):
        if hand is None:
            continue
        if hand.local_rot.shape[1] != skeleton.n_joints:
            raise ValueError("combine: hand motions must be on the same skeleton as the body")
        h = resample(hand, body.rate)
        idx = finger_joint_indices(skeleton, side)
        start = int(rng.integers(0, h.n_frames))
        frames = (start + np.arange(body.n_frames)) % h.n_frames
        rot[:, idx] = h.local_rot[frames][:, idx]
    return Motion(rot, body.root_trans.copy(), body.rate)


# Flexion limits (degrees) of the finger joints: proximal, middle, distal.
FLEX_LIMITS = {"index": (90, 100, 80), "middle": (90, 100, 80), "ring": (90, 100, 80), "pinky": (90, 100, 80), "thumb": (45, 60, 80)}
POSES = {  # flexion fractions per finger (proximal, middle, distal): open, fist, point, pinch
    "open": dict(index=0.0, middle=0.0, ring=0.0, pinky=0.0, thumb=0.0),
    "fist": dict(index=0.9, middle=0.9, ring=0.9, pinky=0.9, thumb=0.6),
    "point": dict(index=0.0, middle=0.9, ring=0.9, pinky=0.9, thumb=0.6),
    "pinch": dict(index=0.5, middle=0.2, ring=0.15, pinky=0.1, thumb=0.5),
}


def procedural_fingers(skeleton: Skeleton, n_frames: int, rate: float, rng: np.random.Generator,
                       mean_hold_s: float = 1.0) -> np.ndarray:
    """Finger local rotations (T, 15 * 2, 3, 3) for both hands in SMPL-H order: smooth blends
    between open, fist, point and pinch poses with random curls and spreads, within joint limits.

    Flexion turns each finger about the axis across the palm (Y for the default template's
    flat T-pose hands); spread turns the proximal joints about the palm normal (Z).
    """
    out = np.empty((n_frames, 30, 3, 3))
    t = np.arange(n_frames) / rate
    for h, side in enumerate(("left", "right")):
        # Key poses every ~mean_hold_s seconds, eased in between, plus small curls.
        n_keys = max(2, int(t[-1] / mean_hold_s) + 2 if n_frames > 1 else 2)
        key_t = np.sort(np.r_[0.0, rng.uniform(0, t[-1] if n_frames > 1 else 1.0, n_keys - 2), t[-1] if n_frames > 1 else 1.0])
        names = list(POSES)
        keys = [POSES[names[i]] for i in rng.integers(0, len(names), n_keys)]
        for f, finger in enumerate(("index", "middle", "pinky", "ring", "thumb")):
            frac_keys = np.array([k[finger] for k in keys]) + rng.uniform(-0.1, 0.25, n_keys)
            frac = np.clip(np.interp(t, key_t, frac_keys), 0.0, 1.0)
            frac = 0.5 - 0.5 * np.cos(np.pi * frac)  # ease: smooth at the limits
            spread = np.deg2rad(rng.uniform(-8, 8)) * (1 - frac) if finger != "thumb" else np.zeros_like(t)
            for seg in range(3):
                ang = np.deg2rad(FLEX_LIMITS[finger][seg]) * frac * rng.uniform(0.85, 1.0)
                axis = flex_axis(finger, side)
                R = kernels.twist_rotation(axis, np.stack([np.cos(ang), np.sin(ang)], -1))
                if seg == 0 and finger != "thumb":
                    R = kernels.twist_rotation(np.array([0.0, 0.0, 1.0]), np.stack([np.cos(spread), np.sin(spread)], -1)) @ R
                out[:, 15 * h + 3 * f + seg] = R
    return out.astype(np.float32)


def random_full_body_motion(skeleton: Skeleton, bodies: list[Motion], hands: dict[str, list[Motion]],
                            rng: np.random.Generator, rate: float = 120.0, speed_range=(0.8, 1.25),
                            mirror_p: float = 0.5, procedural_share: float = 0.0, finger_mix: float = 0.0,
                            finger_flex_deg: float = 0.0) -> Motion:
    """One training motion: a random body take (mirrored with probability `mirror_p`, played at a
    random speed in `speed_range`, resampled to `rate`) with random hand takes for its fingers
    (hands[side] lists retargeted hand motions; an empty list means procedural fingers).
    procedural_share: the probability that a side with hand takes moves procedurally
    all the same (drawn per side after the takes, so that 0 leaves the draws as they were).
    finger_mix: the probability that a side moved by a hand take has each finger start at
    a frame of its own (mix_fingers; drawn after the takes, so that 0 leaves the draws as
    they were). finger_flex_deg: the largest extra flexion (degrees) of a side moved by a
    hand take (flex_fingers; drawn last, so that 0 leaves the draws as they were)."""
    if not bodies:
        raise ValueError("random_full_body_motion: no body motions to draw from")
    body = bodies[int(rng.integers(len(bodies)))]
    if rng.random() < mirror_p:
        body = mirror(body, skeleton)
    body = resample(body, rate, float(rng.uniform(*speed_range)))
    picked = {s: (hands.get(s) or [None])[int(rng.integers(len(hands.get(s) or [None])))] for s in ("left", "right")}
    if procedural_share > 0:
        picked = {s: None if rng.random() < procedural_share else m for s, m in picked.items()}
    out = combine(body, skeleton, picked["left"], picked["right"], rng)
    missing = [s for s in ("left", "right") if picked[s] is None]
    if missing:
        rot = out.local_rot.copy()
        fingers = procedural_fingers(skeleton, out.n_frames, out.rate, rng)
        for h, side in enumerate(("left", "right")):
            if side in missing:
                rot[:, finger_joint_indices(skeleton, side)] = fingers[:, 15 * h: 15 * h + 15]
        out = Motion(rot, out.root_trans, out.rate)
    if finger_mix > 0:
        for side in ("left", "right"):
            if picked[side] is not None and rng.random() < finger_mix:
                out = mix_fingers(out, picked[side], skeleton, side, rng)
    if finger_flex_deg > 0:
        for side in ("left", "right"):
            if picked[side] is not None:
                out = flex_fingers(out, skeleton, side, rng, finger_flex_deg)
    return out
