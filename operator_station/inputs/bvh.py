"""BVH motion-capture files: the parser (hierarchy and motion) and forward kinematics.

A BVH file has a ``HIERARCHY`` (a tree of ``ROOT``/``JOINT`` blocks, each with an ``OFFSET`` from its parent in
the parent's frame, its ``CHANNELS`` and its children, and ``End Site`` leaves with an offset only) and a
``MOTION`` section (``Frames: N``, ``Frame Time: DT`` [s], then N lines of one value per channel, in hierarchy
order; positions in the file's length unit, rotations in degrees).

Forward kinematics: a joint's local rotation is the product of its rotation channels in the order listed
(``Zrotation Xrotation Yrotation`` -> Rz @ Rx @ Ry, intrinsic), its local translation is its offset plus its
position channels (normally the root's only); world = parent world @ local. With every rotation zero the
skeleton is in its rest pose and every joint frame is aligned with the file's axes.

Malformed files raise :class:`shared.errors.DecodeError` with the file, the line and what was expected.
Pure: :func:`parse_bvh` takes the text, :func:`forward_kinematics` arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.errors import DecodeError

__all__ = ["BvhJoint", "BvhMotion", "parse_bvh", "forward_kinematics", "axis_rotation"]

_ROT = {"Xrotation": 0, "Yrotation": 1, "Zrotation": 2}
_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
#: more joints or frames than this is not a motion-capture skeleton
MAX_JOINTS = 1000
MAX_FRAMES = 10_000_000


@dataclass(frozen=True)
class BvhJoint:
    """One joint of the hierarchy.

    Attributes:
        name: the joint's name (unique in the file).
        parent: index of the parent joint (-1 for the root).
        offset: position in the parent's frame at rest, shape (3,) [file unit].
        channels: channel names in file order (``Xposition`` ... ``Zrotation``).
        end_site: offset of the End Site below this joint, shape (3,), or None.
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    end_site: np.ndarray | None = None


@dataclass(frozen=True)
class BvhMotion:
    """A parsed BVH file.

    Attributes:
        joints: in hierarchy (depth-first) order; a parent comes before its children.
        frame_time_s: time between frames [s].
        frames: shape (n_frames, total channels), in joint order then each joint's channel order.
    """

    joints: tuple[BvhJoint, ...]
    frame_time_s: float
    frames: np.ndarray

    def index(self, name: str) -> int:
        """Index of the joint called ``name``; DecodeError listing the joints if there is none."""
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise DecodeError(f"BVH has no joint {name!r}; its joints: {', '.join(j.name for j in self.joints)}",
                          reason="joint")  # fmt: skip


class _Tokens:
    """Whitespace-separated tokens with their line numbers."""

    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self.items = [(tok, n) for n, line in enumerate(text.splitlines(), 1) for tok in line.split()]
        self.i = 0

    def fail(self, what: str) -> DecodeError:
        line = self.items[self.i][1] if self.i < len(self.items) else (self.items[-1][1] if self.items else 1)
        got = repr(self.items[self.i][0]) if self.i < len(self.items) else "the end of the file"
        return DecodeError(f"{self.source}: line {line}: expected {what}, found {got}", reason="bvh")

    def next(self, what: str) -> str:
        if self.i >= len(self.items):
            raise self.fail(what)
        tok = self.items[self.i][0]
        self.i += 1
        return tok

    def expect(self, word: str) -> None:
        if self.i >= len(self.items) or self.items[self.i][0] != word:
            raise self.fail(repr(word))
        self.i += 1

    def number(self, what: str) -> float:
        if self.i >= len(self.items):
            raise self.fail(what)
        try:
            v = float(self.items[self.i][0])
        except ValueError:
            raise self.fail(what) from None
        if not np.isfinite(v):
            raise self.fail(f"a finite {what}")
        self.i += 1
        return v


def _joint(tk: _Tokens, joints: list[BvhJoint], parent: int) -> None:
    """Parse ``NAME { OFFSET x y z CHANNELS n ... (JOINT ...)* (End Site { OFFSET x y z })? }``."""
    name = tk.next("a joint name")
    if any(j.name == name for j in joints):
        raise tk.fail(f"a joint name not used before (duplicate {name!r})")
    if len(joints) >= MAX_JOINTS:
        raise tk.fail(f"at most {MAX_JOINTS} joints")
    tk.expect("{")
    tk.expect("OFFSET")
    offset = np.array([tk.number("an OFFSET value") for _ in range(3)])
    tk.expect("CHANNELS")
    n = tk.number("the number of channels")
    if n not in (0, 1, 2, 3, 4, 5, 6):
        raise tk.fail("a channel count from 0 to 6")
    chans = tuple(tk.next("a channel name") for _ in range(int(n)))
    for c in chans:
        if c not in _ROT and c not in _POS:
            tk.i -= 1
            raise tk.fail(f"a channel name ({', '.join(list(_POS) + list(_ROT))})")
    me = len(joints)
    joints.append(BvhJoint(name, parent, offset, chans))
    end = None
    while True:
        tok = tk.next("JOINT, End Site or '}'")
        if tok == "JOINT":
            _joint(tk, joints, me)
        elif tok == "End":
            tk.expect("Site")
            tk.expect("{")
            tk.expect("OFFSET")
            end = np.array([tk.number("an OFFSET value") for _ in range(3)])
            tk.expect("}")
        elif tok == "}":
            break
        else:
            tk.i -= 1
            raise tk.fail("JOINT, End Site or '}'")
    if end is not None:
        joints[me] = BvhJoint(name, parent, offset, chans, end)


def parse_bvh(text: str, *, source: str = "<bvh>") -> BvhMotion:
    """Parse a BVH file's text (``source`` names it in errors).

    Raises:
        DecodeError: the file, the line and what was expected (unknown keyword, missing brace, wrong number of
            values on a frame line, frame count that does not match, non-positive frame time, ...).
    """
    tk = _Tokens(text, source)
    tk.expect("HIERARCHY")
    tk.expect("ROOT")
    joints: list[BvhJoint] = []
    _joint(tk, joints, -1)
    tk.expect("MOTION")
    tk.expect("Frames:")
    n_frames = tk.number("the number of frames")
    if n_frames != int(n_frames) or not 1 <= n_frames <= MAX_FRAMES:
        raise tk.fail(f"a whole number of frames from 1 to {MAX_FRAMES}")
    tk.expect("Frame")
    tk.expect("Time:")
    dt = tk.number("the frame time [s]")
    if not 1e-4 <= dt <= 10.0:
        tk.i -= 1
        raise tk.fail("a frame time between 0.0001 and 10 s")
    n_ch = sum(len(j.channels) for j in joints)
    rest = tk.items[tk.i:]
    lines: dict[int, list[str]] = {}
    for tok, line in rest:
        lines.setdefault(line, []).append(tok)
    if len(lines) != int(n_frames):
        raise DecodeError(f"{source}: 'Frames: {int(n_frames)}' but {len(lines)} frame lines follow", reason="bvh")
    frames = np.empty((int(n_frames), n_ch))
    for k, (line, toks) in enumerate(lines.items()):
        if len(toks) != n_ch:
            raise DecodeError(f"{source}: line {line}: {len(toks)} values, the hierarchy has {n_ch} channels",
                              reason="bvh")  # fmt: skip
        try:
            frames[k] = [float(t) for t in toks]
        except ValueError:
            raise DecodeError(f"{source}: line {line}: a frame value is not a number", reason="bvh") from None
    if not np.all(np.isfinite(frames)):
        raise DecodeError(f"{source}: frames contain NaN or infinite values", reason="bvh")
    frames.setflags(write=False)
    return BvhMotion(tuple(joints), float(dt), frames)


def axis_rotation(axis: int, angle_rad: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) of ``angle_rad`` (...) about coordinate axis 0 (x), 1 (y) or 2 (z)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j], R[..., j, i], R[..., j, j] = c, -s, s, c
    return R


def forward_kinematics(motion: BvhMotion) -> tuple[np.ndarray, np.ndarray]:
    """World positions (n_frames, n_joints, 3) [file unit] and rotations (n_frames, n_joints, 3, 3) of every
    joint in every frame (rule in the module docstring), in the file's axes."""
    F = motion.frames.shape[0]
    J = len(motion.joints)
    pos = np.zeros((F, J, 3))
    rot = np.zeros((F, J, 3, 3))
    col = 0
    for k, j in enumerate(motion.joints):
        R = np.broadcast_to(np.eye(3), (F, 3, 3)).copy()
        t = np.broadcast_to(j.offset, (F, 3)).copy()
        for c in j.channels:
            v = motion.frames[:, col]
            col += 1
            if c in _ROT:
                R = R @ axis_rotation(_ROT[c], np.deg2rad(v))
            else:
                t[:, _POS[c]] += v
        if j.parent < 0:
            pos[:, k], rot[:, k] = t, R
        else:
            Rp = rot[:, j.parent]
            pos[:, k] = pos[:, j.parent] + np.einsum("fij,fj->fi", Rp, t)
            rot[:, k] = Rp @ R
    return pos, rot
