"""A minimal ULog writer (the file format of PX4's logger, docs.px4.io "ULog File Format") for
synthetic logs in the thrust-map tests: header, flag bits, formats, subscriptions, data."""

import struct

import numpy as np

_TYPES = {"uint64_t": "Q", "float": "f", "uint8_t": "B"}


def _message(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


def write_ulog(path, topics: dict):
    """`topics`: name -> (fields [(type, name, count)], rows (n, k) array in field order,
    the first field being `timestamp` in microseconds)."""
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))
    out += _message(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    for name, (fields, _) in topics.items():
        spec = "".join(f"{t}{f'[{n}]' if n > 1 else ''} {f};" for t, f, n in fields)
        out += _message(b"F", f"{name}:{spec}".encode())
    records = []
    for msg_id, (name, (fields, rows)) in enumerate(topics.items()):
        out += _message(b"A", struct.pack("<BH", 0, msg_id) + name.encode())
        fmt = "<" + "".join(_TYPES[t] * n for t, _, n in fields)
        for row in np.asarray(rows):
            values = [int(v) if c in "QB" else float(v) for v, c in zip(row, fmt[1:])]
            records.append((int(row[0]), struct.pack("<H", msg_id) + struct.pack(fmt, *values)))
    for _, payload in sorted(records, key=lambda r: r[0]):
        out += _message(b"D", payload)
    with open(path, "wb") as f:
        f.write(bytes(out))
