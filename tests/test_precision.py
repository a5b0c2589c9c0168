"""The decoder's precision: picked from the CPU's flags, and bfloat16 really runs in bfloat16."""

from __future__ import annotations

import numpy as np
import pytest

from pathsc.codecs import load_transceiver
from pathsc.codecs.precision import cpu_flags, decoding_at, native_bf16, resolve_precision
from pathsc.maps import generate_map
from pathsc.tiling import TileGrid


def test_auto_picks_bfloat16_only_where_the_cpu_multiplies_it_natively():
    assert resolve_precision("auto", frozenset({"avx2", "avx512_bf16"}))[0] == "bfloat16"
    assert resolve_precision("auto", frozenset({"avx2", "amx_bf16"}))[0] == "bfloat16"
    # AVX-512 without its BF16 extension emulates bfloat16: float32 is faster there
    chosen, reason = resolve_precision("auto", frozenset({"avx2", "avx512f"}))
    assert (chosen, reason) == ("float32", "auto: the CPU has neither AVX-512 BF16 nor AMX")
    assert resolve_precision("bfloat16", frozenset()) == ("bfloat16", "asked for")
    # int8 runs where it is asked for, never by auto (it is judged by check_precision.py)
    assert resolve_precision("int8", frozenset({"avx2"})) == ("int8", "asked for")


def test_an_unknown_precision_is_refused_with_the_choices():
    with pytest.raises(ValueError, match=r"unknown decoder precision 'int4': expected one of"):
        resolve_precision("int4")
    with (
        pytest.raises(ValueError, match="not a resolved decoder precision: 'auto'"),
        decoding_at("auto"),
    ):
        pass


def test_cpu_flags_are_read_from_the_flags_line(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nflags\t\t: fpu avx2 amx_bf16\nbogomips\t: 1\n")
    flags = cpu_flags.__wrapped__(info)
    assert flags == frozenset({"fpu", "avx2", "amx_bf16"})
    assert native_bf16(flags)
    assert cpu_flags.__wrapped__(tmp_path / "absent") == frozenset()


@pytest.mark.parametrize("precision", ["bfloat16", "int8"])
def test_a_reduced_precision_decodes_close_to_float32_but_not_identically(precision):
    image = generate_map(752, seed=4).image
    grid = TileGrid(752, 752, 4)
    codec = load_transceiver("path_sc").with_precision("float32")
    packets = [codec.encode(tile, 0.5, (k,)) for k, tile in enumerate(grid.split(image)[:2])]
    exact = np.stack([t.image for t in codec.decode_batch(packets)]).astype(np.float64)
    reduced = codec.with_precision(precision)
    assert reduced.precision == precision and codec.precision == "float32"
    rounded = np.stack([t.image for t in reduced.decode_batch(packets)]).astype(np.float64)
    psnr = 10 * np.log10(255**2 / np.mean((rounded - exact) ** 2))
    # Some pixels move (the reduced arithmetic ran), the image stays the same picture
    assert np.any(rounded != exact)
    assert psnr > 35.0
    # ... and the shared float32 decoder is untouched by it
    again = np.stack([t.image for t in codec.decode_batch(packets)]).astype(np.float64)
    np.testing.assert_array_equal(again, exact)
