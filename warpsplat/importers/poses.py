"""Poses of a recording: quaternions to matrices, pose tracks interpolated at image stamps (linear in
translation, slerp in rotation) within a bound on the time gap, and nearest-stamp association.

Every failure is a ``ValueError`` whose message starts with what it is about (a file, a topic, a frame).
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial.transform import Rotation, Slerp

from ..camera import check_rigid
from ..constants import IMPORT_QUATERNION_TOLERANCE


def check_rigid_pose(T: np.ndarray, what: str) -> np.ndarray:
    """``T`` if it is a finite rigid 4x4 transform, else ValueError starting with ``what``.  # [4, 4]"""
    check_rigid(torch.as_tensor(np.asarray(T, dtype=np.float64)), what)
    return np.asarray(T, dtype=np.float64)


def pose_matrix(translation, quat_xyzw, what: str) -> np.ndarray:
    """The 4x4 transform of a translation and a unit quaternion (x, y, z, w: ROS's and TUM's order); a
    quaternion farther than IMPORT_QUATERNION_TOLERANCE from unit norm is refused.  # [3], [4] -> [4, 4]"""
    q = np.asarray(quat_xyzw, dtype=np.float64)
    t = np.asarray(translation, dtype=np.float64)
    if not (np.isfinite(q).all() and np.isfinite(t).all()):
        raise ValueError(f"{what}: pose is not finite")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > IMPORT_QUATERNION_TOLERANCE:
        raise ValueError(f"{what}: not a rigid pose: quaternion {q.tolist()} has norm {norm:.4g}, expected 1")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q / norm).as_matrix()
    T[:3, 3] = t
    return T


def check_sorted(stamps, what: str, strict: bool = True) -> np.ndarray:
    """``stamps`` as float64 if finite and increasing (non-decreasing unless ``strict``); else a
    ValueError naming ``what`` and the first out-of-order position.  # [N]"""
    s = np.asarray(stamps, dtype=np.float64)
    if not np.isfinite(s).all():
        raise ValueError(f"{what}: timestamps must be finite")
    d = np.diff(s)
    bad = np.flatnonzero(d <= 0 if strict else d < 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(f"{what}: timestamps are not sorted: entry {i} ({s[i]:.6f} s) follows {s[i - 1]:.6f} s")
    return s


class PoseTrack:
    """Time-stamped rigid poses of one frame, interpolated in between: ``stamps [N]`` (s, increasing),
    ``poses [N, 4, 4]``. One pose is a constant (a static transform)."""

    def __init__(self, stamps, poses, name: str):
        self.name = name
        self.stamps = check_sorted(stamps, name)
        self.poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        if len(self.stamps) != len(self.poses) or not len(self.poses):
            raise ValueError(f"{name}: needs one pose per timestamp and at least one pose")
        self._slerp = (Slerp(self.stamps, Rotation.from_matrix(self.poses[:, :3, :3]))
                       if len(self.stamps) > 1 else None)

    @classmethod
    def from_samples(cls, samples: list, name: str) -> "PoseTrack":
        """From ``[(stamp, pose [4, 4]), ...]`` in recording order: stamps may repeat (the last pose of a
        stamp is kept) but not go back."""
        if not samples:
            raise ValueError(f"{name}: no poses")
        stamps = check_sorted([s for s, _ in samples], name, strict=False)
        keep = np.append(np.diff(stamps) > 0, True)  # the last of equal stamps
        return cls(stamps[keep], np.stack([p for _, p in samples])[keep], name)

    def covers(self, t: float) -> bool:
        return self._slerp is None or self.stamps[0] <= t <= self.stamps[-1]

    def at(self, t: float, max_gap: float) -> np.ndarray:
        """The pose at ``t`` (s): interpolated between the samples around it, which must lie at most
        ``max_gap`` apart (ValueError naming the track otherwise, and when ``t`` is outside the track).  # [4, 4]"""
        if self._slerp is None:
            return self.poses[0].copy()
        if not self.covers(t):
            raise ValueError(f"{self.name}: no pose at {t:.6f} s (poses from {self.stamps[0]:.6f} to "
                             f"{self.stamps[-1]:.6f} s)")
        j = int(np.clip(np.searchsorted(self.stamps, t, side="right"), 1, len(self.stamps) - 1))
        t0, t1 = self.stamps[j - 1], self.stamps[j]
        if t not in (t0, t1) and t1 - t0 > max_gap:
            raise ValueError(f"{self.name}: poses {t1 - t0:.3f} s apart around {t:.6f} s (between {t0:.6f} "
                             f"and {t1:.6f} s), more than --max-pose-gap {max_gap:g} s")
        w = (t - t0) / (t1 - t0)
        T = np.eye(4)
        T[:3, :3] = self._slerp([t]).as_matrix()[0]
        T[:3, 3] = (1.0 - w) * self.poses[j - 1, :3, 3] + w * self.poses[j, :3, 3]
        return T


def associate(a, b, max_diff: float) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` of stamps ``a[i]``, ``b[j]`` closer than ``max_diff``, as TUM's associate.py
    makes them: the closest pairs first, each stamp used once; sorted by ``i``.  # [N], [M] -> pairs"""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    order = np.argsort(b, kind="stable")
    bs = b[order]
    candidates = []
    for i, t in enumerate(a):
        lo, hi = np.searchsorted(bs, t - max_diff, "right"), np.searchsorted(bs, t + max_diff, "left")
        candidates += [(abs(t - bs[k]), i, int(order[k])) for k in range(lo, hi)]
    used_a, used_b, pairs = set(), set(), []
    for _, i, j in sorted(candidates):
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)
