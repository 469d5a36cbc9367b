"""Wire messages: every type round-trips (hypothesis), and the decoder refuses anything malformed with a
typed error and a reason, never another exception."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from shared.channels import N_CHANNELS, lower_bounds, upper_bounds
from shared.errors import DecodeError
from shared.messages import (
    MAX_PAYLOAD_BYTES,
    MESSAGE_TYPES,
    WIRE_VERSION,
    Announcement,
    ClockPing,
    ClockPong,
    ClockState,
    Command,
    EmergencyStop,
    RobotState,
    Telemetry,
    VideoFrame,
    decode,
    decode_as,
)

I64 = st.integers(-(2**63) + 1, 2**63 - 1)
U64 = st.integers(0, 2**63 - 1)
SMALL_STR = st.text(max_size=20)
RUN_IDS = st.text(alphabet="0123456789abcdef", min_size=32, max_size=32)


def vec(n: int, lo: float = -10.0, hi: float = 10.0) -> st.SearchStrategy[np.ndarray]:
    return st.lists(st.floats(lo, hi), min_size=n, max_size=n).map(np.array)


commands = st.builds(
    Command,
    seq=U64,
    t_operator_ns=I64,
    values=st.tuples(*[st.floats(float(a), float(b)) for a, b in zip(lower_bounds(), upper_bounds())]).map(np.array),
    run_id=RUN_IDS,
    key_id=st.text(max_size=64),
    signature=st.binary(max_size=512),
)
clock_states = st.builds(
    ClockState, theta_ns=I64, theta_std_ns=U64, converged=st.booleans(), t_robot_ns=I64, drift_ppm=st.floats(-1e5, 1e5)
)
robot_states = st.builds(
    RobotState, t_robot_ns=I64, l_hand=vec(3), r_hand=vec(3), com=vec(3), l_hand_ref=vec(3), r_hand_ref=vec(3),
    reference_seq=st.integers(-1, 2**40), mode=st.text(max_size=32),
)
frames = st.builds(
    VideoFrame, seq=U64, camera=st.text(max_size=32), t_capture_ns=I64, width=st.integers(1, 4096),
    height=st.integers(1, 4096), jpeg=st.binary(max_size=2000).map(lambda b: b"\xff\xd8" + b),
    state=robot_states, clock=clock_states,
)
info = st.dictionaries(st.text(max_size=64), st.one_of(st.integers(-(2**62), 2**62), st.floats(-1e9, 1e9), SMALL_STR), max_size=8)
telemetry = st.integers(0, 40).flatmap(
    lambda n: st.builds(
        Telemetry, seq=U64, t_robot_ns=I64, joint_names=st.lists(SMALL_STR, min_size=n, max_size=n).map(tuple),
        joint_positions=vec(n), l_hand=vec(3), r_hand=vec(3), com=vec(3), reference=vec(N_CHANNELS),
        reference_source=st.text(max_size=32), info=info,
    )
)
announcements = st.builds(
    Announcement, station=st.sampled_from(["operator", "robot"]), seq=U64, t_ns=I64,
    playout_latency_ns=st.one_of(st.none(), st.integers(0, 60 * 10**9)),
    playout_effective_seq=st.one_of(st.none(), U64), status=st.text(max_size=32), info=info, run_id=RUN_IDS,
    robot_run_id=st.one_of(st.just(""), RUN_IDS),
    key_id=st.text(max_size=64), signature=st.binary(max_size=512),
)
pings = st.builds(ClockPing, seq=U64, t1_ns=I64)
pongs = st.tuples(U64, I64, st.integers(-(2**62), 2**62), st.integers(0, 10**12), RUN_IDS).map(
    lambda x: ClockPong(seq=x[0], t1_ns=x[1], t2_ns=x[2], t3_ns=x[2] + x[3], run_id=x[4])
)
estops = st.builds(EmergencyStop, seq=U64, t_operator_ns=I64, engage=st.booleans(), run_id=RUN_IDS, key_id=st.text(max_size=64),
                   signature=st.binary(max_size=512))
TOP_LEVEL = st.one_of(commands, frames, telemetry, announcements, pings, pongs, estops)


def same(a: object, b: object) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.shape == b.shape and np.array_equal(a, b)
    if hasattr(a, "__dataclass_fields__"):
        return type(a) is type(b) and all(same(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    if isinstance(a, float):
        return isinstance(b, float) and (a == b or (math.isnan(a) and math.isnan(b)))
    return a == b


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(TOP_LEVEL)
def test_every_message_round_trips(msg) -> None:  # type: ignore[no-untyped-def]
    payload = msg.encode()
    assert len(payload) <= MAX_PAYLOAD_BYTES[msg.TYPE]
    out = decode(payload)
    assert same(msg, out)
    assert same(msg, decode_as(type(msg), memoryview(payload)))


def test_every_top_level_type_is_covered() -> None:
    covered = {Command, VideoFrame, Telemetry, Announcement, ClockPing, ClockPong, EmergencyStop}
    assert covered == {c for t, c in MESSAGE_TYPES.items() if t in MAX_PAYLOAD_BYTES}


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=600))
def test_random_bytes_raise_decode_error_only(data: bytes) -> None:
    try:
        decode(data)
    except DecodeError as e:
        assert e.reason
    # (a random byte string that is a valid message is astronomically unlikely, and would be fine)


json_like = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-(2**64), 2**64), st.floats(allow_nan=True), st.text(max_size=10),
              st.binary(max_size=10)),
    lambda children: st.one_of(st.lists(children, max_size=5), st.dictionaries(st.text(max_size=8), children, max_size=5)),
    max_leaves=20,
)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(TOP_LEVEL, st.data())
def test_mutated_fields_raise_decode_error_only(msg, data) -> None:  # type: ignore[no-untyped-def]
    body = msgpack.unpackb(msg.encode(), raw=False)
    field = data.draw(st.sampled_from(sorted(body)))
    action = data.draw(st.sampled_from(["delete", "replace", "add"]))
    if action == "delete":
        del body[field]
    elif action == "replace":
        body[field] = data.draw(json_like)
    else:
        body[data.draw(st.text(min_size=1, max_size=8))] = data.draw(json_like)
    try:
        payload = msgpack.packb(body, use_bin_type=True)
    except (OverflowError, TypeError, ValueError):
        return
    try:
        decode(payload)
    except DecodeError as e:
        assert e.reason


def _body(msg) -> dict:  # type: ignore[no-untyped-def]
    return msgpack.unpackb(msg.encode(), raw=False)


RUN = "0123456789abcdef" * 2


def _cmd() -> Command:
    return Command(seq=1, t_operator_ns=5, values=0.5 * (lower_bounds() + upper_bounds()), run_id=RUN)


@pytest.mark.parametrize(
    "mutate, reason",
    [
        (lambda b: b.update(v=WIRE_VERSION + 1), "version"),
        (lambda b: b.pop("v"), "version"),
        (lambda b: b.update(type="teleport"), "unknown_type"),
        (lambda b: b.pop("seq"), "missing"),
        (lambda b: b.update(extra=1), "unknown_field"),
        (lambda b: b.update(seq="1"), "type"),
        (lambda b: b.update(seq=True), "type"),
        (lambda b: b.update(seq=-1), "range"),
        (lambda b: b["values"].__setitem__(0, float("nan")), "nan"),
        (lambda b: b["values"].__setitem__(0, float("inf")), "nan"),
        (lambda b: b.update(values=b["values"][:-1]), "channels"),
        (lambda b: b.update(channel_set="cmd19-deadbeef"), "channels"),
        (lambda b: b.update(run_id="ABC"), "run_id"),
        (lambda b: b.update(run_id=RUN.upper()), "run_id"),
        (lambda b: b.pop("run_id"), "missing"),
    ],
)
def test_command_rejections_have_their_reason(mutate, reason: str) -> None:  # type: ignore[no-untyped-def]
    b = _body(_cmd())
    mutate(b)
    with pytest.raises(DecodeError) as e:
        decode(msgpack.packb(b, use_bin_type=True))
    assert e.value.reason == reason


def test_oversized_payload_is_refused_before_unpacking() -> None:
    b = _body(_cmd())
    b["key_id"] = "x" * 5000
    with pytest.raises(DecodeError) as e:
        decode(msgpack.packb(b, use_bin_type=True))
    assert e.value.reason == "oversized"
    with pytest.raises(DecodeError) as e:
        decode(b"\x00" * (5 * 1024 * 1024))
    assert e.value.reason == "oversized"


def test_not_msgpack_and_not_a_map() -> None:
    for payload, reason in [(b"\xc1", "malformed"), (msgpack.packb([1, 2]), "malformed"), (b"", "malformed")]:
        with pytest.raises(DecodeError) as e:
            decode(payload)
        assert e.value.reason == reason


def test_deep_nesting_is_a_decode_error() -> None:
    payload = b"\x91" * 100_000 + b"\x00"  # 100k nested one-element arrays
    with pytest.raises(DecodeError):
        decode(payload)


def test_frame_must_be_jpeg_and_pong_ordered() -> None:
    f = VideoFrame(seq=0, camera="head", t_capture_ns=0, width=1, height=1, jpeg=b"PNG")
    with pytest.raises(DecodeError) as e:
        decode(f.encode())
    assert e.value.reason == "not_jpeg"
    with pytest.raises(DecodeError):
        decode(ClockPong(seq=0, t1_ns=0, t2_ns=10, t3_ns=5, run_id=RUN).encode())


def test_decode_as_wrong_type() -> None:
    with pytest.raises(DecodeError) as e:
        decode_as(Command, ClockPing(seq=0, t1_ns=0).encode())
    assert e.value.reason == "wrong_type"


def test_decoded_arrays_are_read_only() -> None:
    out = decode(_cmd().encode())
    assert isinstance(out, Command)
    with pytest.raises(ValueError):
        out.values[0] = 1.0


def test_version_1_payload_is_refused_with_how_to_fix() -> None:
    b = _body(_cmd())
    b["v"] = 1
    b.pop("run_id")
    with pytest.raises(DecodeError) as e:
        decode_as(Command, msgpack.packb(b, use_bin_type=True))
    assert e.value.reason == "version"
    assert "same Prescient version" in str(e.value)


def test_each_key_has_its_own_limit_on_the_raw_length() -> None:
    from shared.messages import check_payload_size

    check_payload_size("command", MAX_PAYLOAD_BYTES["command"])
    for kind in ("command", "estop", "clock_pong", "announcement"):
        with pytest.raises(DecodeError) as e:
            check_payload_size(kind, MAX_PAYLOAD_BYTES[kind] + 1)
        assert e.value.reason == "oversized"
    # decode_as applies the type's limit before unpacking, not only the global 4 MiB one
    big = msgpack.packb({"v": WIRE_VERSION, "type": "command", "pad": [[]] * 5000}, use_bin_type=True)
    with pytest.raises(DecodeError) as e:
        decode_as(Command, big)
    assert e.value.reason == "oversized"


@pytest.mark.parametrize("header", [b"\xdd\xff\xff\xff\xff", b"\xdf\xff\xff\xff\xff", b"\xdb\xff\xff\xff\xff",
                                    b"\xc6\xff\xff\xff\xff"])
def test_declared_huge_containers_are_refused_before_allocation(header: bytes) -> None:
    """A 4-byte header declaring 4 G items (array, map, str, bin) inside a small command payload."""
    payload = msgpack.packb({"v": WIRE_VERSION, "type": "command"}, use_bin_type=True)[:-0 or None]
    payload = b"\x83" + payload[1:] + msgpack.packb("x") + header
    with pytest.raises(DecodeError) as e:
        decode_as(Command, payload)
    assert e.value.reason in ("oversized", "malformed")


def test_signed_content_is_canonical_across_decode() -> None:
    a = Announcement(station="operator", seq=3, t_ns=7, run_id=RUN, playout_latency_ns=900_000_000,
                     info={"b": True, "a": 1.5, "c": "x"})
    out = decode_as(Announcement, a.encode())
    assert out.signed_content() == a.signed_content()
    assert _cmd().signed_content() == decode_as(Command, _cmd().encode()).signed_content()
