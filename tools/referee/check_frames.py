#!/usr/bin/env python3
"""Referee for the project's MAVLink v2 frames: decode them with pymavlink and compare.

Usage: check_frames.py FRAMES.bin EXPECTED.jsonl

FRAMES.bin is a concatenation of MAVLink 2 frames. EXPECTED.jsonl has one JSON object per
frame, in order: {"msgid", "sysid", "seq", "fields": {...}} plus optionally "compid",
"name" and "len" (payload length on the wire). Field names are pymavlink's (common.xml).

Every frame must decode with pymavlink's strict parser (robust_parsing off, so a bad CRC
raises), and its id, header and fields must match: integers and arrays exactly, floats
within 1e-6 relative after rounding the expected value to f32 (NaN must be NaN). Each frame
is also re-packed by pymavlink and must equal our bytes exactly (same zero-truncation).
Prints per-type counts and "N passed, M failed"; exits non-zero on any failure.
"""

import json
import math
import struct
import sys
from collections import Counter

from pymavlink.dialects.v20 import common as mavlink

REL_TOL = 1e-6


def as_f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def same_value(got, want):
    if isinstance(want, list):
        return isinstance(got, (list, tuple)) and len(got) == len(want) and all(
            same_value(g, w) for g, w in zip(got, want)
        )
    if isinstance(want, float) or isinstance(got, float):
        got, want = float(got), as_f32(float(want))
        if math.isnan(want) or math.isnan(got):
            return math.isnan(want) and math.isnan(got)
        return got == want or abs(got - want) <= REL_TOL * max(abs(got), abs(want))
    return got == want


class Rejected:
    """A frame (or stray bytes) that pymavlink's strict parser refused."""

    def __init__(self, reason):
        self.reason = reason


def decode_all(data):
    """Everything pymavlink's strict parser finds in data, in order: messages, and a
    Rejected for each frame it refuses (it skips the frame's bytes and goes on)."""
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = False
    items = []
    for i in range(len(data)):
        try:
            msg = mav.parse_char(data[i : i + 1])
        except mavlink.MAVError as e:
            items.append(Rejected(str(e)))
            continue
        if msg is not None:
            items.append(msg)
    return items, mav


def check_frame(msg, want):
    errors = []
    if isinstance(msg, Rejected):
        return ["pymavlink rejected the frame: %s" % msg.reason]
    if msg.get_type() == "BAD_DATA":
        return ["pymavlink reports BAD_DATA: %r" % getattr(msg, "reason", "")]
    if msg.get_msgId() not in mavlink.mavlink_map or isinstance(msg, mavlink.MAVLink_unknown):
        # Unknown ids are passed through without any CRC check.
        return ["unknown message id %d (CRC not checked)" % msg.get_msgId()]
    hdr = msg.get_header()
    for key, got in (
        ("msgid", msg.get_msgId()),
        ("sysid", msg.get_srcSystem()),
        ("compid", msg.get_srcComponent()),
        ("seq", msg.get_seq()),
        ("name", msg.get_type()),
        ("len", hdr.mlen),
    ):
        if key in want and got != want[key]:
            errors.append("%s: got %r, want %r" % (key, got, want[key]))
    if msg.get_signed():
        errors.append("frame is signed")
    for name, value in want.get("fields", {}).items():
        if not hasattr(msg, name):
            errors.append("no field %s" % name)
        elif not same_value(getattr(msg, name), value):
            errors.append("%s: got %r, want %r" % (name, getattr(msg, name), value))
    # Byte-exact: pymavlink packs the decoded message to the same frame.
    packer = mavlink.MAVLink(None, srcSystem=hdr.srcSystem, srcComponent=hdr.srcComponent)
    packer.seq = hdr.seq
    ours = bytes(msg.get_msgbuf())
    try:
        theirs = bytes(msg.pack(packer))
    except Exception as e:  # noqa: BLE001 - any failure to re-pack is a mismatch
        theirs = b""
        errors.append("pymavlink cannot re-pack: %s" % e)
    if theirs and ours != theirs:
        errors.append("re-packed bytes differ: ours %s, pymavlink %s" % (ours.hex(), theirs.hex()))
    return errors


def main(argv):
    if len(argv) != 3:
        print("usage: check_frames.py FRAMES.bin EXPECTED.jsonl", file=sys.stderr)
        return 2
    with open(argv[1], "rb") as f:
        data = f.read()
    with open(argv[2]) as f:
        expected = [json.loads(line) for line in f if line.strip()]

    messages, mav = decode_all(data)
    passed, failed = 0, 0
    per_type = Counter()
    if len(messages) < len(expected):
        print("frames %d..%d missing: pymavlink found only %d" % (len(messages), len(expected) - 1, len(messages)))
        failed += len(expected) - len(messages)
    for i, want in enumerate(expected[: len(messages)]):
        errors = check_frame(messages[i], want)
        if errors:
            failed += 1
            for e in errors:
                print("frame %d (%s): %s" % (i, want.get("name", want.get("msgid")), e))
        else:
            passed += 1
            per_type[messages[i].get_type()] += 1
    if len(messages) > len(expected):
        print("%d unexpected extra frames" % (len(messages) - len(expected)))
        failed += len(messages) - len(expected)
    consumed = sum(len(m.get_msgbuf()) for m in messages if not isinstance(m, Rejected))
    if consumed != len(data):
        print("%d of %d bytes are not part of any frame" % (len(data) - consumed, len(data)))
        failed += 1
    if mav.total_receive_errors:
        print("pymavlink counted %d receive errors" % mav.total_receive_errors)
        failed += 1

    for name, count in sorted(per_type.items()):
        print("  %-32s %d" % (name, count))
    print("%d passed, %d failed" % (passed, failed))
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
