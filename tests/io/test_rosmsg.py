"""Bulk encoding and decoding against rosbags' own serialize/deserialize."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from estwork.errors import DataError
from estwork.io.messages import LAYOUTS
from estwork.io.rosmsg import decode_bulk, encode_bulk, floats_from_message
from tests.io.msgbuild import message_from_floats

STORES = {False: get_typestore(Stores.ROS1_NOETIC), True: get_typestore(Stores.ROS2_HUMBLE)}
frame_ids = st.text(alphabet="abcxyz_/0123456789", max_size=12)
stamps = st.integers(0, 2**31 - 1).flatmap(
    lambda s: st.integers(0, 999_999_999).map(lambda ns: s * 10**9 + ns)
)
values = st.floats(allow_nan=False, allow_infinity=False, width=64)


def _serialize(cdr: bool, msg: object, msgtype: str) -> bytes:
    ts = STORES[cdr]
    return bytes(ts.serialize_cdr(msg, msgtype) if cdr else ts.serialize_ros1(msg, msgtype))


@st.composite
def messages(draw: st.DrawFn) -> tuple[str, bool, list[tuple[int, np.ndarray, str, str]]]:
    msgtype = draw(st.sampled_from(sorted(LAYOUTS)))
    cdr = draw(st.booleans())
    n = draw(st.integers(1, 6))
    layout = LAYOUTS[msgtype]
    rows = []
    for _ in range(n):
        floats = np.array(draw(st.lists(values, min_size=layout.n_floats, max_size=layout.n_floats)))
        child = draw(frame_ids) if layout.child_frame else ""
        rows.append((draw(stamps), floats, draw(frame_ids), child))
    return msgtype, cdr, rows


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages())
def test_bulk_decode_equals_rosbags_deserialize(case: tuple[str, bool, list]) -> None:
    msgtype, cdr, rows = case
    layout = LAYOUTS[msgtype]
    ts = STORES[cdr]
    payloads = [
        _serialize(
            cdr,
            message_from_floats(ts, layout, t, f, frame_id=fr, child_frame_id=ch, seq=i),
            msgtype,
        )
        for i, (t, f, fr, ch) in enumerate(rows)
    ]
    lengths = np.array([len(p) for p in payloads])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    # shift the buffer by a few bytes so that fields are misaligned in memory
    pad = b"\x00" * 3
    raw = pad + b"".join(payloads)
    t_recv = np.arange(len(rows), dtype=np.int64)
    dec = decode_bulk(layout, raw, starts + len(pad), lengths, t_recv, cdr=cdr, where="test")
    for i, p in enumerate(payloads):
        msg = ts.deserialize_cdr(p, msgtype) if cdr else ts.deserialize_ros1(p, msgtype)
        t_ref, f_ref, frame_ref, child_ref = floats_from_message(msg, layout)
        assert dec.t_ns[i] == t_ref
        np.testing.assert_array_equal(dec.floats[i], f_ref)
        assert frame_ref in dec.frame_ids
        if layout.child_frame:
            assert child_ref in dec.child_frame_ids
    assert set(dec.frame_ids) == {r[2] for r in rows}


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages())
def test_bulk_encode_produces_rosbags_bytes(case: tuple[str, bool, list]) -> None:
    msgtype, cdr, rows = case
    layout = LAYOUTS[msgtype]
    ts = STORES[cdr]
    t0, _f0, frame, child = rows[0]
    t_ns = np.array([r[0] for r in rows], dtype=np.int64)
    floats = np.stack([r[1] for r in rows])
    encoded = encode_bulk(layout, t_ns, floats, frame_id=frame, child_frame_id=child, cdr=cdr)
    for i in range(len(rows)):
        ref = _serialize(
            cdr,
            message_from_floats(
                ts, layout, int(t_ns[i]), floats[i], frame_id=frame, child_frame_id=child, seq=i
            ),
            msgtype,
        )
        assert encoded[i].tobytes() == ref
    del t0


def test_a_payload_of_the_wrong_size_is_a_data_error() -> None:
    layout = LAYOUTS["sensor_msgs/msg/Imu"]
    row = encode_bulk(layout, np.array([5]), np.zeros((1, layout.n_floats)), frame_id="imu", cdr=False)[0]
    raw = row.tobytes()[:-8]
    with pytest.raises(DataError, match="does not fit"):
        decode_bulk(layout, raw, np.array([0]), np.array([len(raw)]), np.array([5]), cdr=False, where="x")


def test_big_endian_cdr_is_refused_so_that_callers_fall_back() -> None:
    layout = LAYOUTS["geometry_msgs/msg/PointStamped"]
    row = bytearray(encode_bulk(layout, np.array([5]), np.zeros((1, 3)), frame_id="w", cdr=True)[0].tobytes())
    row[1] = 0  # CDR_BE
    with pytest.raises(DataError, match="not little-endian"):
        decode_bulk(
            layout,
            bytes(row),
            np.array([0]),
            np.array([len(row)]),
            np.array([5]),
            cdr=True,
            where="x",
        )
