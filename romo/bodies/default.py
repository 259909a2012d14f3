"""The built-in template: SMPL-H topology with adult proportions and the 73-marker suit.

Built from named landmarks. Joint heights and segment lengths are fractions of
stature from Drillis and Contini's anthropometric table (as given in Winter,
*Biomechanics and Motor Control of Human Movement*, Fig. 4.1); hand and finger
segments split the hand length with the usual phalanx proportions. Markers
sit 1 cm off the skin at their landmarks, over the body surface approximated
from segment breadths.

Rest pose: T-pose, Z up, facing -Y, the actor's left at +X, palms down with
the thumbs forward, feet flat at z = 0.
"""
from __future__ import annotations

import numpy as np

from romo.bodies.layout import MarkerLayout
from romo.bodies.skeleton import Skeleton
from romo.bodies.template import BodyTemplate

STATURE = 1.75  # metres
SKIN = 0.01  # markers sit this far off the skin

BODY_JOINTS = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle", "right_ankle",
    "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
)
FINGERS = ("index", "middle", "pinky", "ring", "thumb")  # SMPL-H order
BODY_PARENTS = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19)

# Heights as fractions of stature (Drillis & Contini, via Winter Fig. 4.1).
H_SHOULDER, H_HIP, H_KNEE, H_ANKLE = 0.818, 0.530, 0.285, 0.039
H_CHIN, H_NIPPLE = 0.870, 0.720
# Lengths and breadths as fractions of stature (same table).
L_UPPER_ARM, L_FOREARM, L_HAND = 0.186, 0.146, 0.108
W_SHOULDERS, W_HIPS, L_FOOT, W_FOOT, L_HEAD = 0.259, 0.191, 0.152, 0.055, 0.130
# Fractions of hand length: palm (wrist to knuckles), and each finger's phalanges.
PALM = 0.45
PHALANGES = {  # proximal, middle, distal (+ tip), fractions of hand length
    "index": (0.23, 0.14, 0.14), "middle": (0.25, 0.16, 0.14), "ring": (0.23, 0.15, 0.14),
    "pinky": (0.18, 0.11, 0.12), "thumb": (0.24, 0.18, 0.16),
}
KNUCKLE_SPREAD = {"index": -0.36, "middle": -0.12, "ring": 0.12, "pinky": 0.34}  # fractions of hand breadth, -Y is forward
HAND_BREADTH = 0.047  # fraction of stature (metacarpal breadth)


def joint_names() -> tuple[str, ...]:
    """The 52 SMPL-H joint names in SMPL-H order (22 body joints, then 15 per hand)."""
    hands = tuple(f"{side}_{finger}{i}" for side in ("left", "right") for finger in FINGERS for i in (1, 2, 3))
    return BODY_JOINTS + hands


def joint_parents() -> tuple[int, ...]:
    """(52,) parent index of each SMPL-H joint (-1 for the pelvis), topological."""
    parents = list(BODY_PARENTS)
    for wrist in (20, 21):
        for _ in FINGERS:
            base = len(parents)
            parents += [wrist, base, base + 1]
    return tuple(parents)


def _hand_joints(side: int, wrist: np.ndarray, H: float) -> dict[str, np.ndarray]:
    """Finger joints (and fingertips) of one hand; side +1 left (+X), -1 right."""
    hand = L_HAND * H
    breadth = HAND_BREADTH * H
    out = {}
    for finger in ("index", "middle", "ring", "pinky"):
        knuckle = wrist + [side * PALM * hand, KNUCKLE_SPREAD[finger] * breadth, 0.0]
        p = knuckle
        out[f"{finger}1"] = p
        for i, frac in enumerate(PHALANGES[finger]):
            p = p + [side * frac * hand, 0.0, 0.0]
            out[f"{finger}{i + 2}" if i < 2 else f"{finger}_tip"] = p
    # Thumb: from the carpometacarpal joint near the wrist, forward (-Y) and out at 45 degrees.
    cmc = wrist + [side * 0.10 * hand, -0.35 * breadth, -0.01 * H]
    direction = np.array([side * np.sqrt(0.5), -np.sqrt(0.5), 0.0])
    p = cmc
    out["thumb1"] = p
    for i, frac in enumerate(PHALANGES["thumb"]):
        p = p + direction * frac * hand
        out[f"thumb{i + 2}" if i < 2 else "thumb_tip"] = p
    return out


def rest_joints(H: float = STATURE) -> dict[str, np.ndarray]:
    """Named rest positions (metres): the 52 joints plus fingertips and a few body landmarks."""
    x_hip = 0.5 * 0.55 * W_HIPS * H  # hip joint centres lie inside the hip breadth
    x_shoulder = 0.5 * W_SHOULDERS * H - 0.025  # glenohumeral centre under the acromion
    z_shoulder = H_SHOULDER * H - 0.03
    j = {
        "pelvis": [0, 0, H_HIP * H + 0.03], "spine1": [0, 0.01, 0.600 * H], "spine2": [0, 0.015, 0.665 * H],
        "spine3": [0, 0.01, H_NIPPLE * H], "neck": [0, 0.02, 0.845 * H], "head": [0, 0.0, 0.900 * H],
        "head_top": [0, 0.0, H], "chin": [0, -0.09, H_CHIN * H],
    }
    for side, s in (("left", 1), ("right", -1)):
        j[f"{side}_hip"] = [s * x_hip, 0, H_HIP * H]
        j[f"{side}_knee"] = [s * x_hip, 0, H_KNEE * H]
        j[f"{side}_ankle"] = [s * x_hip, 0.02, H_ANKLE * H]
        heel_y = 0.02 + 0.2 * L_FOOT * H  # the ankle is a fifth of the foot length in front of the heel
        j[f"{side}_heel"] = [s * x_hip, heel_y, 0.0]
        j[f"{side}_foot"] = [s * x_hip, heel_y - 0.72 * L_FOOT * H, 0.02]  # ball of the foot
        j[f"{side}_toe"] = [s * x_hip, heel_y - L_FOOT * H, 0.0]
        j[f"{side}_collar"] = [s * 0.03 * H, 0.0, 0.80 * H]
        j[f"{side}_shoulder"] = [s * x_shoulder, 0.0, z_shoulder]
        j[f"{side}_elbow"] = [s * (x_shoulder + L_UPPER_ARM * H), 0.0, z_shoulder]
        wrist = np.array([s * (x_shoulder + (L_UPPER_ARM + L_FOREARM) * H), 0.0, z_shoulder])
        j[f"{side}_wrist"] = wrist
        for name, p in _hand_joints(s, wrist, H).items():
            j[f"{side}_{name}"] = p
    return {k: np.asarray(v, np.float64) for k, v in j.items()}


def _radius(segment: str, H: float) -> float:
    """Approximate half-thickness of a body part (metres) for placing markers on its surface."""
    return {
        "head": 0.095, "neck": 0.06, "torso_front": 0.11, "torso_back": 0.10, "upper_arm": 0.045, "elbow": 0.04,
        "forearm": 0.035, "wrist": 0.028, "hand": 0.015, "finger": 0.009, "thigh": 0.075, "knee": 0.05,
        "shin": 0.045, "ankle": 0.035, "foot": 0.03,
    }[segment] * H / STATURE


def body_markers(j: dict[str, np.ndarray], H: float = STATURE):
    """The 53 front-waist body markers: name -> (position, [(joint, weight), ...])."""
    r = lambda s: _radius(s, H) + SKIN  # noqa: E731
    lerp = lambda a, b, t: (1 - t) * j[a] + t * j[b]  # noqa: E731
    up, fwd = np.array([0, 0, 1.0]), np.array([0, -1.0, 0])
    m = {}
    m["ARIEL"] = (j["head_top"] + SKIN * up, [("head", 1.0)])
    for side, s in (("L", 1), ("R", -1)):
        head = j["head"] + [0, 0, 0.045 * H / STATURE]
        m[f"{side}FHD"] = (head + [s * 0.055, -r("head") * 0.85, 0.0], [("head", 1.0)])
        m[f"{side}BHD"] = (head + [s * 0.055, r("head") * 0.85, -0.01], [("head", 1.0)])
    m["C7"] = (j["neck"] + [0, r("neck"), -0.01], [("neck", 0.5), ("spine3", 0.5)])
    m["T10"] = (j["spine2"] + [0, r("torso_back"), 0.0], [("spine2", 1.0)])
    m["CLAV"] = (np.array([0, -r("torso_front") * 0.75, 0.815 * H]), [("spine3", 1.0)])
    m["STRN"] = (np.array([0, -r("torso_front"), 0.74 * H]), [("spine3", 1.0)])
    for side, s in (("L", 1), ("R", -1)):
        p = "left" if s > 0 else "right"
        sh, el, wr = j[f"{p}_shoulder"], j[f"{p}_elbow"], j[f"{p}_wrist"]
        m[f"{side}FSH"] = (sh + [s * 0.0, -r("upper_arm") - 0.01, 0.03], [(f"{p}_collar", 0.4), (f"{p}_shoulder", 0.6)])
        m[f"{side}BSH"] = (sh + [s * 0.0, r("upper_arm") + 0.01, 0.03], [(f"{p}_collar", 0.4), (f"{p}_shoulder", 0.6)])
        m[f"{side}UPA"] = (lerp(f"{p}_shoulder", f"{p}_elbow", 0.5) + r("upper_arm") * up, [(f"{p}_shoulder", 1.0)])
        m[f"{side}ELB"] = (el + [0, r("elbow"), 0.0], [(f"{p}_shoulder", 0.3), (f"{p}_elbow", 0.7)])  # lateral (back in T-pose)
        m[f"{side}IEL"] = (el + [0, -r("elbow"), 0.0], [(f"{p}_shoulder", 0.3), (f"{p}_elbow", 0.7)])  # medial
        m[f"{side}FRM"] = (lerp(f"{p}_elbow", f"{p}_wrist", 0.55) + r("forearm") * up, [(f"{p}_elbow", 1.0)])
        m[f"{side}IWR"] = (wr + r("wrist") * fwd, [(f"{p}_elbow", 0.4), (f"{p}_wrist", 0.6)])  # thumb side
        m[f"{side}OWR"] = (wr - r("wrist") * fwd, [(f"{p}_elbow", 0.4), (f"{p}_wrist", 0.6)])  # little-finger side
        m[f"{side}IHAND"] = (j[f"{p}_index1"] + [-s * 0.01, 0, r("hand")], [(f"{p}_wrist", 1.0)])
        m[f"{side}OHAND"] = (j[f"{p}_pinky1"] + [-s * 0.01, 0, r("hand")], [(f"{p}_wrist", 1.0)])
    # Waist: front and back, left / middle / right, on the pelvis.
    z_waist = j["pelvis"][2] + 0.04 * H / STATURE
    for side, x in (("L", 0.12), ("M", 0.0), ("R", -0.12)):
        depth = 0.85 if side != "M" else 1.0
        m[f"{side}FWT"] = (np.array([x * H / STATURE, -r("torso_front") * depth, z_waist]), [("pelvis", 0.8), ("spine1", 0.2)])
        m[f"{side}BWT"] = (np.array([x * H / STATURE, r("torso_back") * depth, z_waist]), [("pelvis", 0.8), ("spine1", 0.2)])
    for side, s in (("L", 1), ("R", -1)):
        p = "left" if s > 0 else "right"
        kn, an = j[f"{p}_knee"], j[f"{p}_ankle"]
        m[f"{side}THI"] = (lerp(f"{p}_hip", f"{p}_knee", 0.55) + [s * r("thigh"), 0, 0], [(f"{p}_hip", 1.0)])
        m[f"{side}KNE"] = (kn + [s * r("knee"), 0, 0], [(f"{p}_hip", 0.3), (f"{p}_knee", 0.7)])
        m[f"{side}KNI"] = (kn + [-s * r("knee"), 0, 0], [(f"{p}_hip", 0.3), (f"{p}_knee", 0.7)])
        m[f"{side}SHN"] = (lerp(f"{p}_knee", f"{p}_ankle", 0.5) + [0, -r("shin"), 0], [(f"{p}_knee", 1.0)])
        m[f"{side}ANK"] = (an + [s * r("ankle"), 0, 0], [(f"{p}_knee", 0.3), (f"{p}_ankle", 0.7)])
        m[f"{side}HEL"] = (j[f"{p}_heel"] + [0, SKIN, 0.03], [(f"{p}_ankle", 1.0)])
        m[f"{side}MT5"] = (j[f"{p}_foot"] + [s * (0.5 * W_FOOT * H + SKIN), 0, 0.0], [(f"{p}_ankle", 0.5), (f"{p}_foot", 0.5)])
        m[f"{side}MT1"] = (j[f"{p}_foot"] + [-s * (0.5 * W_FOOT * H * 0.8 + SKIN), 0, 0.0], [(f"{p}_ankle", 0.5), (f"{p}_foot", 0.5)])
        m[f"{side}TOE"] = (j[f"{p}_toe"] + [0, 0.01, 0.03], [(f"{p}_foot", 1.0)])
    return m


def finger_markers(j: dict[str, np.ndarray], H: float = STATURE):
    """The 20 ten-finger markers on the backs of the fingers: name -> (position, [(joint, weight)])."""
    up = np.array([0, 0, 1.0])
    dorsal = (_radius("finger", H) + SKIN) * up
    m = {}
    for side, p in (("L", "left"), ("R", "right")):
        mid = lambda a, b: 0.5 * (j[a] + j[b])  # noqa: E731
        m[f"{side}THM3"] = (mid(f"{p}_thumb2", f"{p}_thumb3") + dorsal, [(f"{p}_thumb2", 1.0)])
        m[f"{side}THM6"] = (j[f"{p}_thumb_tip"] + dorsal, [(f"{p}_thumb3", 1.0)])
        for finger, code in (("index", "IDX"), ("ring", "RNG"), ("pinky", "PNK")):
            m[f"{side}{code}3"] = (mid(f"{p}_{finger}2", f"{p}_{finger}3") + dorsal, [(f"{p}_{finger}2", 1.0)])
        m[f"{side}MID0"] = (0.7 * j[f"{p}_middle1"] + 0.3 * j[f"{p}_middle2"] + dorsal, [(f"{p}_middle1", 1.0)])
        for finger, code in (("index", "IDX"), ("middle", "MID"), ("ring", "RNG"), ("pinky", "PNK")):
            m[f"{side}{code}6"] = (j[f"{p}_{finger}_tip"] + dorsal, [(f"{p}_{finger}3", 1.0)])
    return m


# Marker order of ../shared/data/occlusion (front_waist, then ten_finger).
BODY_MARKERS = tuple(
    "ARIEL LFHD LBHD RFHD RBHD C7 T10 CLAV STRN LFSH LBSH LUPA LELB LIEL LFRM LIWR LOWR LIHAND LOHAND RFSH RBSH "
    "RUPA RELB RIEL RFRM RIWR ROWR RIHAND ROHAND LFWT MFWT RFWT LBWT MBWT RBWT LTHI LKNE LKNI LSHN LANK LHEL LMT5 "
    "LMT1 LTOE RTHI RKNE RKNI RSHN RANK RHEL RMT5 RMT1 RTOE".split()
)
FINGER_MARKERS = tuple(
    "LTHM3 LTHM6 LIDX3 LIDX6 LMID0 LMID6 LRNG3 LRNG6 LPNK3 LPNK6 RTHM3 RTHM6 RIDX3 RIDX6 RMID0 RMID6 RRNG3 RRNG6 "
    "RPNK3 RPNK6".split()
)


def build_default_template(stature: float = STATURE) -> BodyTemplate:
    """Builds the default 52-joint, 73-marker template for an adult of `stature` metres."""
    j = rest_joints(stature)
    names, parents = joint_names(), joint_parents()
    skeleton = Skeleton.from_rest_joints(names, parents, np.stack([j[n] for n in names]))
    specs = {**body_markers(j, stature), **finger_markers(j, stature)}
    order = BODY_MARKERS + FINGER_MARKERS
    rest = np.stack([specs[n][0] for n in order])
    weights = np.zeros((len(order), len(names)))
    for i, n in enumerate(order):
        for joint, w in specs[n][1]:
            weights[i, skeleton.index(joint)] = w
    parts = np.array([0] * len(BODY_MARKERS) + [1 if n[0] == "L" else 2 for n in FINGER_MARKERS], np.int8)
    return BodyTemplate(skeleton, MarkerLayout(order, parts, rest, weights))
