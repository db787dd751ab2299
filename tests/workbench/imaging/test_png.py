"""workbench.imaging.png: Pillow PNG with fixed parameters – round trips, determinism, bad data."""

from __future__ import annotations

import io

import numpy as np
import pytest

from workbench.imaging.png import decode_png, encode_png, write_png


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_png_round_trip_and_pillow_agrees(channels):
    from PIL import Image

    rng = np.random.default_rng(channels)
    img = rng.integers(0, 256, (13, 29, channels), dtype=np.uint8)
    data = encode_png(img)
    assert np.array_equal(decode_png(data), img)
    pil = np.asarray(Image.open(io.BytesIO(data)))
    assert np.array_equal(pil.reshape(img.shape), img)
    # ...and we read Pillow's own PNGs, whatever filters and levels it chose.
    buf = io.BytesIO()
    Image.fromarray(img[..., 0] if channels == 1 else img).save(buf, "PNG", optimize=True)
    assert np.array_equal(decode_png(buf.getvalue()).reshape(img.shape), img)


def test_a_two_dimensional_image_is_gray_and_a_palette_image_is_expanded():
    from PIL import Image

    gray = np.arange(6 * 7, dtype=np.uint8).reshape(6, 7)
    assert decode_png(encode_png(gray)).shape == (6, 7, 1)
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[1:3, 1:4] = (200, 10, 30)
    buf = io.BytesIO()
    Image.fromarray(rgb).convert("P", palette=Image.Palette.ADAPTIVE, colors=4).save(buf, "PNG")
    np.testing.assert_array_equal(decode_png(buf.getvalue()), rgb)


def test_png_bytes_are_deterministic_and_validated():
    img = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    assert encode_png(img) == encode_png(img.copy())
    assert encode_png(img) == encode_png(np.asfortranarray(img))  # memory layout does not matter
    with pytest.raises(ValueError):
        encode_png(img.astype(np.float32))
    with pytest.raises(ValueError):
        encode_png(np.zeros((0, 3, 3), np.uint8))
    with pytest.raises(ValueError, match="not a PNG"):
        decode_png(b"GIF89a")
    bad = bytearray(encode_png(img))
    bad[20] ^= 0xFF  # inside IHDR
    with pytest.raises(ValueError, match="CRC"):
        decode_png(bytes(bad))
    with pytest.raises(ValueError):
        decode_png(encode_png(img)[:40])  # truncated in IDAT


def test_only_the_chunks_an_image_needs_no_timestamp():
    data = encode_png(np.zeros((3, 3, 4), np.uint8))
    chunks, pos = [], 8
    while pos < len(data):
        length = int.from_bytes(data[pos:pos + 4], "big")
        chunks.append(data[pos + 4:pos + 8])
        pos += 12 + length
    assert chunks[0] == b"IHDR" and chunks[-1] == b"IEND"
    assert set(chunks) <= {b"IHDR", b"IDAT", b"IEND"}


def test_write_png_is_atomic_and_returns_the_path(tmp_path):
    img = np.full((2, 3, 3), 7, np.uint8)
    path = write_png(tmp_path / "a.png", img)
    assert path == str(tmp_path / "a.png")
    np.testing.assert_array_equal(decode_png(open(path, "rb").read()), img)
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]  # no temporary left behind
