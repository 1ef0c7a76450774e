#!/usr/bin/env python3
"""An independent encoder written from PROTOCOL.md alone, used to cross-check the golden
vectors in tests/golden.rs. Run: python3 crates/ubk-proto/tools/second_impl.py"""
import math
import struct


def crc16(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def cobs(data: bytes) -> bytes:
    out, block = bytearray(), bytearray()
    for b in data:
        if b == 0:
            out += bytes([len(block) + 1]) + block
            block = bytearray()
        else:
            block.append(b)
            if len(block) == 254:
                out += b"\xff" + block
                block = bytearray()
    out += bytes([len(block) + 1]) + block
    return bytes(out)


def frame(payload: bytes) -> bytes:
    return cobs(payload + struct.pack("<H", crc16(payload))) + b"\x00"


def pack_quat(w, x, y, z) -> int:
    c = [w, x, y, z]
    n = math.sqrt(sum(v * v for v in c))
    i = max(range(4), key=lambda k: (abs(c[k]), -k))
    s = (1 if c[i] >= 0 else -1) / n
    bits, slot = i << 42, 0
    for k in range(4):
        if k == i:
            continue
        code = max(-8191, min(8191, round(c[k] * s * 8191 * math.sqrt(2))))
        bits |= (code & 0x3FFF) << (14 * slot)
        slot += 1
    return bits


def sample(seq, t, qbits, flags):
    packed = qbits | (flags << 44)
    return struct.pack("<BBI", 0x02, seq, t) + packed.to_bytes(6, "little")


def name(s):
    return s.encode().ljust(16, b"\x00")


# Calibration body (PROTOCOL.md 3.7): parts u8, then 18 x i16: gyro zero (1/256 count),
# accel offset (1/16 count), accel scale - 1 (2^-14), mag offset (1/16 count),
# soft iron - I (xx yy zz xy xz yz, 2^-14).
calibration = struct.pack("<B18h", 0b111, 128, -64, 0, 16, -32, 0, 164, -82, 0,
                          1600, -640, 4800, 1638, -819, 0, 82, -41, 0)

vectors = {
    "sample identity": sample(7, 1_000_000, 0, 0b101),
    "sample 90 deg about z": sample(255, 0xFFFFFFF0, pack_quat(math.sqrt(0.5), 0, 0, math.sqrt(0.5)), 0b010),
    "hello": struct.pack("<BHBBB12sBHHBHIHH16s", 0x01, 2, 0, 1, 2,
                         bytes([0x10, 0x20, 0x30, 0x40, 0x50, 0x60, 0x70, 0x80, 0x90, 0xA0, 0xB0, 0xC0]),
                         0x17, 0, 400, 0, 3900, 20996, 1526, 1300, name("forearm-L")),
    "raw sample": struct.pack("<BBI3h3H3h", 0x03, 8, 1_005_000, -12, 3, 256, 1526, 1530, 1400, -300, 120, 0),
    "status": struct.pack("<BIHhHHHH", 0x04, 60_000_000, 3700, -550, 1, 0, 2, 3),
    "ack": struct.pack("<BBBI", 0x05, 42, 0x86, 123_456),
    "nack": struct.pack("<BBBB", 0x06, 43, 0x85, 5),
    "start streaming": struct.pack("<BBHB", 0x81, 1, 200, 0b011),
    "stop streaming": struct.pack("<BB", 0x82, 2),
    "identify": struct.pack("<BBH", 0x83, 3, 3000),
    "set name": struct.pack("<BB16s", 0x84, 4, name("hand-R")),
    "calibrate gyro bias": struct.pack("<BBH", 0x85, 5, 2000),
    "set time": struct.pack("<BBI", 0x86, 6, 0x01020304),
    "get info": struct.pack("<BB", 0x87, 7),
    "reboot": struct.pack("<BB", 0x88, 0),
    "calibration": bytes([0x07]) + calibration,
    "read calibration": struct.pack("<BB", 0x89, 8),
    "write calibration": struct.pack("<BB", 0x8A, 9) + calibration,
    "clear calibration": struct.pack("<BB", 0x8B, 10),
    "start calibration motion": struct.pack("<BBH", 0x8C, 11, 20000),
}

assert crc16(b"123456789") == 0x29B1
for label, payload in vectors.items():
    print(f"{label}: {' '.join(f'{b:02x}' for b in frame(payload))}")
