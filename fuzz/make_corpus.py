#!/usr/bin/env python3
"""Writes the binary seed files of fuzz/corpus/sem_tiff/ (small TIFFs of each layout the
reader handles, with Zeiss, FEI and semvis metadata) and fuzz/corpus/ply/. Run from the
repository root: python3 fuzz/make_corpus.py. Text seeds are kept as files directly."""
import json
import os
import struct

ZEISS = ("0\r\n0\r\n1.116500e-007\r\n2\r\nDP_DETECTOR_CHANNEL\r\nSignal A = InLens\r\n"
         "DP_IMAGE_STORE\r\nStore resolution = 1024 * 768\r\nDP_DWELL_TIME\r\nDwell Time = 3.2 \xb5s\r\n"
         "AP_MAG\r\nMag =  25.00 K X\r\nAP_WD\r\nWD =  4.1 mm\r\nAP_WIDTH\r\nWidth = 4.572 \xb5m\r\n"
         "AP_PIXEL_SIZE\r\nPixel Size = 8.9 nm\r\nAP_STAGE_AT_T\r\nStage at T =  12.5 \xb0\r\n"
         "AP_ACTUALKV\r\nEHT =  5.00 kV\r\nAP_IPROBE\r\nI Probe = 1.2 nA\r\nDP_SEM\r\nSem = Supra 55\r\n"
         ).encode("latin-1")
FEI = (b"[System]\r\nSystemType=Quanta FEG 250\r\n[Beam]\r\nHV=10000\r\n[EBeam]\r\nHFW=2.56e-05\r\n"
       b"WD=0.0101\r\nBeamCurrent=3.4e-11\r\n[Scan]\r\nPixelWidth=2.5e-08\r\nDwelltime=3e-06\r\n"
       b"[Stage]\r\nStageT=0.2617993878\r\n[Detectors]\r\nName=ETD\r\n[Image]\r\nMagCanvasRealWidth=0.128\r\n")
SEMVIS = json.dumps({"semvis": {"magnification": 500, "pixel_size_m": 4e-7, "vendor": "semvis",
                                "detector": "SE2", "width": 4, "height": 4}}).encode()


def tiff(width, height, bits, samples, photometric, data, extra=(), big=False, compression=1,
         tile=None, colormap=None):
    """A one-strip (or one-tile) TIFF; extra: (tag, type, count, bytes) entries."""
    e = ">" if big else "<"
    entries = []
    blobs = []

    def add(tag, typ, count, payload):
        entries.append((tag, typ, count, payload))

    add(256, 3, 1, struct.pack(e + "H", width))
    add(257, 3, 1, struct.pack(e + "H", height))
    add(258, 3, samples, struct.pack(e + "H" * samples, *([bits] * samples)))
    add(259, 3, 1, struct.pack(e + "H", compression))
    add(262, 3, 1, struct.pack(e + "H", photometric))
    add(277, 3, 1, struct.pack(e + "H", samples))
    if colormap is not None:
        add(320, 3, len(colormap), struct.pack(e + "H" * len(colormap), *colormap))
    if tile:
        add(322, 3, 1, struct.pack(e + "H", tile))
        add(323, 3, 1, struct.pack(e + "H", tile))
        add(324, 4, 1, b"DATA")
        add(325, 4, 1, struct.pack(e + "I", len(data)))
    else:
        add(273, 4, 1, b"DATA")
        add(278, 3, 1, struct.pack(e + "H", height))
        add(279, 4, 1, struct.pack(e + "I", len(data)))
    for item in extra:
        add(*item)
    entries.sort()
    header = (b"MM\x00\x2a" if big else b"II\x2a\x00") + struct.pack(e + "I", 8)
    ifd_size = 2 + 12 * len(entries) + 4
    offset = 8 + ifd_size
    out_entries = b""
    data_offset = None
    for tag, typ, count, payload in entries:
        if payload == b"DATA":
            data_offset_entry = len(out_entries)
            out_entries += struct.pack(e + "HHI", tag, typ, count) + b"\0\0\0\0"
            data_offset = data_offset_entry
            continue
        if len(payload) <= 4:
            out_entries += struct.pack(e + "HHI", tag, typ, count) + payload.ljust(4, b"\0")
        else:
            out_entries += struct.pack(e + "HHII", tag, typ, count, offset)
            blobs.append(payload)
            offset += len(payload) + (len(payload) & 1)
    image_offset = offset
    out_entries = (out_entries[:data_offset + 8] + struct.pack(e + "I", image_offset) +
                   out_entries[data_offset + 12:])
    body = b"".join(b + (b"\0" if len(b) & 1 else b"") for b in blobs)
    return header + struct.pack(e + "H", len(entries)) + out_entries + b"\0\0\0\0" + body + data


def ascii_tag(tag, text):
    return (tag, 2, len(text) + 1, text + b"\0")


def main():
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "corpus")
    out = os.path.join(root, "sem_tiff")
    os.makedirs(out, exist_ok=True)
    grey8 = bytes((7 * i) % 256 for i in range(16 * 12))
    grey16 = b"".join(struct.pack("<H", (977 * i) % 65536) for i in range(8 * 8))
    files = {
        "zeiss_grey8.tif": tiff(16, 12, 8, 1, 1, grey8, [ascii_tag(34118, ZEISS)]),
        "fei_grey16.tif": tiff(8, 8, 16, 1, 1, grey16, [ascii_tag(34682, FEI)]),
        "semvis_json.tif": tiff(4, 4, 8, 1, 1, bytes(range(16)), [ascii_tag(270, SEMVIS)]),
        "rgb8.tif": tiff(4, 4, 8, 3, 2, bytes((5 * i) % 256 for i in range(48))),
        "palette8.tif": tiff(4, 4, 8, 1, 3, bytes(range(16)),
                             colormap=[257 * (i % 256) for i in range(768)]),
        "miniswhite_be.tif": tiff(4, 4, 8, 1, 0, bytes(range(0, 160, 10)), big=True),
        "packbits8.tif": tiff(8, 2, 8, 1, 1, bytes([0xF9, 0x10, 0x07] + list(range(8))),
                              compression=32773),
        "bilevel.tif": tiff(8, 4, 1, 1, 1, bytes([0xAA, 0x55, 0xF0, 0x0F])),
        "tiled8.tif": tiff(16, 16, 8, 1, 1, bytes(range(256)), tile=16),
        "grey_alpha8.tif": tiff(4, 4, 8, 2, 1, bytes(range(32)),
                                [(338, 3, 1, struct.pack("<H", 2))]),
    }
    for name, data in files.items():
        with open(os.path.join(out, name), "wb") as f:
            f.write(data)
    ply = os.path.join(root, "ply")
    os.makedirs(ply, exist_ok=True)
    vertices = [(0, 0, 0), (1e-6, 0, 0), (0, 1e-6, 0), (0, 0, 1e-6)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    head = ("ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty double x\n"
            "property double y\nproperty double z\nelement face 4\n"
            "property list uchar int vertex_indices\nend_header\n").encode()
    body = b"".join(struct.pack("<3d", *v) for v in vertices)
    body += b"".join(struct.pack("<B3i", 3, *t) for t in faces)
    with open(os.path.join(ply, "tetra_binary.ply"), "wb") as f:
        f.write(head + body)
    head = ("ply\nformat binary_little_endian 1.0\ncomment float vertices, a confidence, ushort indices\n"
            "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "property uchar confidence\nelement face 1\nproperty uchar flags\n"
            "property list uchar ushort vertex_index\nend_header\n").encode()
    body = b"".join(struct.pack("<3fB", *v, 9) for v in vertices[:3])
    body += struct.pack("<BB3H", 1, 3, 0, 1, 2)
    with open(os.path.join(ply, "float_ushort_binary.ply"), "wb") as f:
        f.write(head + body)


if __name__ == "__main__":
    main()
