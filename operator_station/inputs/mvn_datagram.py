"""The Xsens MVN network-stream datagram of message type 02 (pose, quaternions): parse and encode.

Layout (MVN real-time network streaming protocol specification; all fields big-endian)::

    header, 24 bytes
      6 s   ID string "MXTP02" ("MXTP" + the message type, here "02")
      4 u32 sample counter
      1 u8  datagram counter (bit 7 set: last datagram of this sample; bits 0-6: its index)
      1 u8  number of items (segments in this datagram)
      4 u32 time code [ms since the start of the recording]
      1 u8  character (avatar) id
      1 u8  number of body segments (0 in older versions)
      1 u8  number of props
      1 u8  number of finger-tracking segments
      2     reserved
      2 u16 payload size [bytes] (0 in older versions)
    then per item, 32 bytes
      4 u32 segment id (1..23 the body, MVN order: :data:`operator_station.inputs.skeleton.SEGMENTS`)
      12 3 x f32 position x, y, z [m], Z-up world, floor at z = 0
      16 4 x f32 orientation quaternion q0 (real), q1, q2, q3

A full body is 24 + 23 x 32 = 760 bytes, one datagram per sample at about 60 Hz. Items after the 23 body
segments (props, fingers: ids above 23) are skipped. A sample split over several datagrams (not the case for a
body) is refused.

:func:`parse_mvn_datagram` raises :class:`shared.errors.DecodeError` (``reason`` names the check) on anything
else; :func:`encode_mvn_datagram` is its inverse (the simulated sender, tests).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from operator_station.inputs.skeleton import SEGMENTS, Pose
from shared.errors import DecodeError

__all__ = ["HEADER_SIZE", "SEGMENT_SIZE", "N_BODY_SEGMENTS", "MvnPose", "parse_mvn_datagram", "encode_mvn_datagram",
           "quaternion_to_matrix", "matrix_to_quaternion"]  # fmt: skip

HEADER_SIZE = 24
SEGMENT_SIZE = 32
N_BODY_SEGMENTS = 23
#: largest datagram accepted (bodies with props and fingers stay far below) [bytes]
MAX_DATAGRAM_SIZE = 8192
_HEADER = struct.Struct(">6sIBBIBBBB2xH")
_ITEM = np.dtype([("id", ">u4"), ("pos", ">f4", (3,)), ("quat", ">f4", (4,))])
#: quaternions whose norm is further than this from 1 are refused (float32 on the wire: ~1e-7)
QUAT_NORM_TOL = 1e-3
#: positions further than this from the world origin are refused [m]
MAX_POSITION_M = 1000.0


@dataclass(frozen=True)
class MvnPose:
    """One parsed pose datagram.

    Attributes:
        sample_counter: MVN's sample index.
        time_code_ms: time since the start of the recording [ms].
        character_id: the avatar.
        positions_m: shape (23, 3), body segments in id order [m] (Z-up).
        quaternions: shape (23, 4), (q0 real, q1, q2, q3), unit norm.
    """

    sample_counter: int
    time_code_ms: int
    character_id: int
    positions_m: np.ndarray
    quaternions: np.ndarray

    def pose(self) -> Pose:
        """Positions and rotation matrices by segment name (:data:`operator_station.inputs.skeleton.SEGMENTS`)."""
        R = quaternion_to_matrix(self.quaternions)
        return ({n: self.positions_m[i] for i, n in enumerate(SEGMENTS)}, {n: R[i] for i, n in enumerate(SEGMENTS)})


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) (q0 real first)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)  # fmt: skip


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) (q0 real first, q0 >= 0) of a rotation matrix (3, 3) (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    i = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if i == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif i == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif i == 2:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    out = np.asarray(q)
    out /= np.linalg.norm(out)
    return out if out[0] >= 0 else -out


def _header(data: bytes) -> tuple[int, int, int, int, int, int]:
    """(sample counter, datagram counter, items, time code, character, payload size) after checking them."""
    if len(data) < HEADER_SIZE:
        raise DecodeError(f"MVN datagram of {len(data)} bytes is shorter than its {HEADER_SIZE}-byte header "
                          "(truncated)", reason="truncated")  # fmt: skip
    if len(data) > MAX_DATAGRAM_SIZE:
        raise DecodeError(f"MVN datagram of {len(data)} bytes exceeds {MAX_DATAGRAM_SIZE}", reason="oversized")
    ident, sample, dgram, items, tc, char, _nbody, _nprops, _nfing, size = _HEADER.unpack_from(data)
    if ident[:4] != b"MXTP":
        raise DecodeError(f"not an MVN datagram: starts with {ident[:4]!r}, not b'MXTP' (is another program "
                          "sending to this port?)", reason="magic")  # fmt: skip
    if ident[4:] != b"02":
        raise DecodeError(f"MVN message type {ident[4:]!r} is not b'02' (pose, quaternions): choose 'Position + "
                          "Orientation (Quaternion)' in MVN's network streamer", reason="type")  # fmt: skip
    if dgram != 0x80:
        raise DecodeError(f"MVN datagram counter {dgram:#04x}: a pose split over several datagrams is not "
                          "supported (send the body only: no props or finger tracking)", reason="split")  # fmt: skip
    payload = len(data) - HEADER_SIZE
    if size not in (0, payload):
        raise DecodeError(f"MVN header announces a payload of {size} bytes, the datagram carries {payload} "
                          "(truncated)", reason="truncated")  # fmt: skip
    if payload != items * SEGMENT_SIZE:
        raise DecodeError(f"MVN payload of {payload} bytes does not hold the announced {items} items of "
                          f"{SEGMENT_SIZE} bytes (truncated or corrupt)", reason="truncated")  # fmt: skip
    return sample, dgram, items, tc, char, size


def parse_mvn_datagram(data: bytes) -> MvnPose:
    """Parse one MXTP02 datagram (layout in the module docstring).

    Raises:
        DecodeError: truncated, oversized, wrong magic or type, split sample, body segments missing or
            repeated, non-finite or absurd values, non-unit quaternions (``reason`` says which).
    """
    sample, _dgram, items, tc, char, _size = _header(bytes(data))
    rec = np.frombuffer(data, dtype=_ITEM, count=items, offset=HEADER_SIZE)
    ids = rec["id"].astype(np.int64)
    body = (ids >= 1) & (ids <= N_BODY_SEGMENTS)
    got = ids[body]
    if got.size != N_BODY_SEGMENTS or np.unique(got).size != N_BODY_SEGMENTS:
        missing = sorted(set(range(1, N_BODY_SEGMENTS + 1)) - set(got.tolist()))
        raise DecodeError(f"MVN pose lacks body segments (missing ids {missing}, {got.size} body items for "
                          f"{np.unique(got).size} distinct ids; need ids 1..23 once each)", reason="segments")  # fmt: skip
    order = np.argsort(got)
    with np.errstate(invalid="ignore"):  # signalling NaNs on the wire: checked just below
        pos = rec["pos"][body][order].astype(np.float64)
        quat = rec["quat"][body][order].astype(np.float64)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
        raise DecodeError("MVN pose has NaN or infinite values", reason="nan")
    if np.any(np.abs(pos) > MAX_POSITION_M):
        raise DecodeError(f"MVN pose has a segment further than {MAX_POSITION_M:g} m from the origin "
                          "(positions must be in metres)", reason="range")  # fmt: skip
    norms = np.linalg.norm(quat, axis=1)
    if np.any(np.abs(norms - 1.0) > QUAT_NORM_TOL):
        i = int(np.argmax(np.abs(norms - 1.0)))
        raise DecodeError(f"MVN pose: quaternion of segment {i + 1} ({SEGMENTS[i]}) has norm {norms[i]:.4f}, not 1",
                          reason="quaternion")  # fmt: skip
    pos.setflags(write=False)
    quat.setflags(write=False)
    return MvnPose(int(sample), int(tc), int(char), pos, quat)


def encode_mvn_datagram(pose: Pose, *, sample_counter: int, time_code_ms: int, character_id: int = 0) -> bytes:
    """The MXTP02 datagram of ``pose`` (all 23 :data:`SEGMENTS` by name; positions [m], rotations (3, 3)).

    Args:
        pose: positions and rotation matrices by segment name.
        sample_counter: MVN's sample index (u32, wraps).
        time_code_ms: time since the start [ms] (u32, wraps).
        character_id: the avatar (u8).
    """
    pos, rot = pose
    rec = np.zeros(N_BODY_SEGMENTS, dtype=_ITEM)
    for i, name in enumerate(SEGMENTS):
        rec[i] = (i + 1, pos[name], matrix_to_quaternion(rot[name]))
    payload = rec.tobytes()
    header = _HEADER.pack(b"MXTP02", sample_counter & 0xFFFFFFFF, 0x80, N_BODY_SEGMENTS, time_code_ms & 0xFFFFFFFF,
                          character_id & 0xFF, N_BODY_SEGMENTS, 0, 0, len(payload))  # fmt: skip
    return header + payload
