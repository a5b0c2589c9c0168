"""The coded digital link and the channel-use accounting: hand counts, loss far below and far
above an MCS's threshold, budgets never exceeded, and the LDPC link's block error rate
against Sionna's own end-to-end chain."""

from __future__ import annotations

import itertools
import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pathsc.budget import kept_for_budget, semantic_channel_uses
from pathsc.channels import ChannelConfig
from pathsc.codecs.base import NO_MCS, Packet, index_side_bits, side_information
from pathsc.codecs.image import ImageTransceiver, TileBudget, best_fit, image_dimensions
from pathsc.digital.accounting import (
    coded_channel_uses,
    payload_capacity_bits,
    segment,
)
from pathsc.digital.ldpc import CodedLink, block_error_rate
from pathsc.digital.mcs import MCS_TABLE, LinkAdaptation, mcs
from pathsc.link import Uplink
from pathsc.maps import generate_map

QPSK_HALF, QAM16_THREE_QUARTERS = mcs(3), mcs(7)


def _semantic(kept: int, tokens: int = 225, symbol_dim: int = 32) -> Packet:
    rng = np.random.default_rng(kept)
    return Packet(
        codec="path_sc",
        delta=kept / tokens,
        tile_height=375,
        tile_width=375,
        token_rows=15,
        token_cols=15,
        kept_indices=np.sort(rng.choice(tokens, kept, replace=False)).astype(np.uint16),
        symbol_dim=symbol_dim,
        symbols=rng.standard_normal(kept * symbol_dim).astype(np.float32) * 0.7,
    )


@pytest.fixture(scope="module")
def tile() -> np.ndarray:
    return np.ascontiguousarray(generate_map(750, seed=5, preset="rural").image[:375, :375])


def test_the_mcs_table_is_the_expected_range():
    assert [s.name for s in (MCS_TABLE[0], MCS_TABLE[-1])] == ["BPSK r=0.333", "256QAM r=0.833"]
    assert all(a.efficiency < b.efficiency for a, b in itertools.pairwise(MCS_TABLE))
    with pytest.raises(ValueError, match="MCS index 13 outside the table"):
        mcs(13)


def test_channel_uses_match_a_hand_count():
    # 45 of 225 tokens x 32 reals: 1,440 reals = 720 complex uses. Side information: 45 x 8 bits
    # = 360 > 225, so a 225-bit bitmap, sent as 29 bytes = 232 bits; one block of 232 bits
    # rounded to 256, + 24 CRC = 280 bits, at QPSK r=1/2: 560 coded bits = 280 uses.
    packet = _semantic(45).with_channel(mcs=QPSK_HALF.index)
    assert len(side_information(packet.kept_indices, 225)) == 29
    sent = Uplink(ChannelConfig("awgn", 12.0)).send(packet)
    assert sent.channel_uses == 720 + 280
    assert sent.airtime_s == pytest.approx(1000 / 10e6)
    # DeiT-SC: every token, no side information: 225 x 32 / 2 = 3,600 uses.
    assert semantic_channel_uses(225, 225, 32, QPSK_HALF) == 3600
    # 1,000 JPEG bytes = 8,000 bits, one block (8,000 is a multiple of 32) + 24 CRC = 8,024
    # bits at 16QAM r=3/4: ceil(8,024 / 0.75 / 4) = 2,675 uses.
    assert coded_channel_uses(8000, QAM16_THREE_QUARTERS) == 2675
    # 20,000 bits need 3 blocks of at most 8,424 payload bits: 6,688 (rounded to 32) + 24 CRC
    # = 6,712 bits each, at r=1/2 and 2 bits per use: 6,712 uses each.
    layout = segment(20_000, QPSK_HALF)
    assert (layout.blocks, layout.block_bits, layout.channel_uses) == (3, 6712, 3 * 6712)


def test_side_information_is_a_bitmap_or_an_index_list_of_the_counted_size():
    few = np.array([3, 200], np.uint16)  # 2 x 8 bits < 225: an index list
    assert index_side_bits(2, 225) == 16
    assert side_information(few, 225) == bytes([3, 200])
    many = np.arange(0, 225, 3, dtype=np.uint16)  # 75 x 8 > 225: a bitmap
    bitmap = np.unpackbits(np.frombuffer(side_information(many, 225), np.uint8))[:225]
    assert np.flatnonzero(bitmap).tolist() == many.tolist()
    assert side_information(np.arange(225, dtype=np.uint16), 225) == b""  # all: nothing


def test_analog_airtime_does_not_depend_on_the_snr_but_coded_airtime_does():
    deit = _semantic(225)
    airtimes = {snr: Uplink(ChannelConfig("awgn", snr)).send(deit).airtime_s for snr in (0, 18)}
    assert airtimes[0] == airtimes[18] == pytest.approx(3600 / 10e6)
    # The control: the same bytes sent digitally cost fewer uses at a higher SNR.
    digital = Packet("jpeg", 1.0, 375, 375, payload=bytes(range(256)) * 4, payload_bits=8192)
    coded = {snr: Uplink(ChannelConfig("awgn", snr)).send(digital).airtime_s for snr in (0, 18)}
    assert coded[18] < coded[0] / 3


def test_a_digital_packet_is_lost_far_below_its_threshold_and_intact_far_above():
    payload = np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8).tobytes()
    packet = Packet("avif", 1.0, 375, 375, payload=payload, payload_bits=8 * len(payload))
    packet = packet.with_channel(mcs=QAM16_THREE_QUARTERS.index)
    low = Uplink(ChannelConfig("awgn", 0.0)).send(packet)
    assert low.erased and low.payload == b""
    high = Uplink(ChannelConfig("awgn", 25.0)).send(packet)
    assert not high.erased and high.payload == payload
    assert high.mcs == low.mcs == QAM16_THREE_QUARTERS.index  # the transmitter's choice held


def test_a_digital_packets_hint_rides_after_the_image_and_shares_its_cost_and_fate():
    payload = np.random.default_rng(2).integers(0, 256, 3000, dtype=np.uint8).tobytes()
    hint = bytes(range(40))
    plain = Packet("avif", 1.0, 375, 375, payload=payload, payload_bits=8 * len(payload))
    plain = plain.with_channel(mcs=QAM16_THREE_QUARTERS.index)
    hinted = plain.with_obstacle_hint(hint)
    clean = Uplink(ChannelConfig("awgn", 25.0))
    bare, carried = clean.send(plain), clean.send(hinted)
    assert carried.payload == payload and carried.obstacle_hint == hint
    assert bare.obstacle_hint == b""  # the control: nothing rides after a bare image
    # The hint's bytes are coded in the same payload: they cost channel uses
    scheme = QAM16_THREE_QUARTERS
    assert carried.channel_uses == coded_channel_uses(8 * (len(payload) + 40), scheme)
    assert bare.channel_uses == coded_channel_uses(8 * len(payload), scheme)
    assert carried.channel_uses > bare.channel_uses
    # ... and are lost with the image
    lost = Uplink(ChannelConfig("awgn", 0.0)).send(hinted)
    assert lost.erased and lost.payload == b"" and lost.obstacle_hint == b""
    # At capacity as well
    ideal = Uplink(ChannelConfig("awgn", 25.0), "capacity_bound").send(hinted)
    assert ideal.payload == payload and ideal.obstacle_hint == hint


def test_a_budgeted_image_leaves_its_hint_room_in_the_same_budget(tile):
    scheme = LinkAdaptation().choose(12.0, "awgn")
    budget = TileBudget(3000, scheme)
    transmitter = ImageTransceiver("avif", budget=budget)
    reserving = transmitter.reserving(200)
    assert reserving.budget.payload_bytes == budget.payload_bytes - 200
    assert transmitter.budget.reserved_bytes == 0  # the original is untouched
    point = reserving.choose(tile)
    assert point is not None and len(point.payload) <= budget.payload_bytes - 200
    packet = reserving.encode(tile).with_obstacle_hint(bytes(200))
    sent = Uplink(ChannelConfig("awgn", 12.0)).send(packet)
    assert sent.channel_uses <= 3000
    assert ImageTransceiver("avif").reserving(200).budget is None  # no budget, nothing to leave
    assert TileBudget(3000, scheme, reserved_bytes=10**9).payload_bytes == 0


def test_side_information_lost_in_a_deep_fade_loses_the_semantic_packet():
    packet = _semantic(45)
    lost = [
        Uplink(ChannelConfig("rayleigh_block", 12.0), seed=s).send(packet).erased for s in range(60)
    ]
    # Link adaptation keeps the side information's loss near its 10 % target in block fading.
    assert 0 < sum(lost) <= 15
    clean = [Uplink(ChannelConfig("awgn", 12.0), seed=s).send(packet).erased for s in range(20)]
    assert not any(clean)  # the control: no fading, no loss


def test_payloads_decoded_together_get_the_outcomes_they_get_alone():
    """The coded link decodes payloads in flight together, those of one code in shared
    decoder calls; each payload's outcome must be the one it gets decoded alone, in the
    order given, with payloads of two codes, an erased one and an empty one among them."""
    link, rng = CodedLink(), np.random.default_rng(11)
    waterfall = ChannelConfig("awgn", 1.0)  # QPSK r = 1/2 of these blocks fails about half
    flights = []
    for i in range(24):
        payload = rng.integers(0, 256, 29 + 40 * (i % 3), dtype=np.uint8).tobytes()
        scheme = QPSK_HALF if i % 4 else mcs(0)
        flights.append(link.transmit(payload, scheme, waterfall, np.random.default_rng(i)))
    erased = ChannelConfig("awgn", 1.0, erasure_probability=1.0)
    flights.insert(5, link.transmit(b"\x01" * 29, QPSK_HALF, erased, np.random.default_rng(0)))
    flights.insert(9, link.transmit(b"", QPSK_HALF, waterfall, np.random.default_rng(0)))
    together = link.receive(flights)
    alone = [link.receive([flight])[0] for flight in flights]
    assert together == alone
    failed = [out.payload is None for out in alone]
    # The control: the waterfall loses some payloads and keeps others, so an outcome handed
    # to the wrong payload would show.
    assert 3 <= sum(failed) <= len(failed) - 3
    assert all(o.payload == f.payload for o, f in zip(alone, flights, strict=True) if o.payload)
    assert together[5].payload is None and together[9] == alone[9] and together[9].blocks == 0


def test_an_epochs_packets_sent_together_equal_the_packets_sent_one_by_one():
    packets = [_semantic(45 + k).with_channel(uav_id=k, epoch=2) for k in range(40)]
    avif = Packet("avif", 1.0, 375, 375, payload=bytes(range(256)) * 4, payload_bits=8192)
    packets.insert(7, avif.with_channel(uav_id=40, epoch=2))
    uplink = Uplink(ChannelConfig("rayleigh_block", 12.0), seed=3)
    alone = [uplink.send(packet) for packet in packets]
    together = uplink.send_many(packets)
    for a, b in zip(alone, together, strict=True):
        assert (a.erased, a.channel_uses, a.mcs, a.fading_gain, a.airtime_s) == (
            b.erased,
            b.channel_uses,
            b.mcs,
            b.fading_gain,
            b.airtime_s,
        )
        assert np.array_equal(a.symbols, b.symbols) and a.payload == b.payload
    lost = sum(p.erased for p in alone)
    assert 0 < lost < len(alone)  # the control: block fading lost some side information


def test_link_adaptation_picks_faster_schemes_at_higher_snr_and_hedges_against_fading():
    adaptation = LinkAdaptation()
    awgn = [adaptation.choose(snr, "awgn").efficiency for snr in (0, 6, 12, 18, 24)]
    assert awgn == sorted(awgn) and awgn[0] < awgn[-1]
    for snr in (6, 12, 18):
        assert (
            adaptation.choose(snr, "rayleigh_block").efficiency
            < adaptation.choose(snr, "awgn").efficiency
        )
    with pytest.raises(ValueError, match="target loss must be in"):
        LinkAdaptation(target_loss=0.0)


@settings(max_examples=60, deadline=None)
@given(uses=st.integers(1, 200_000), index=st.integers(0, len(MCS_TABLE) - 1))
def test_the_payload_capacity_is_the_largest_payload_that_fits(uses, index):
    scheme = MCS_TABLE[index]
    bits = payload_capacity_bits(uses, scheme)
    assert coded_channel_uses(bits, scheme) <= uses
    assert coded_channel_uses(bits + 1, scheme) > uses  # and one bit more does not fit


@settings(max_examples=40, deadline=None)
@given(tile_uses=st.integers(0, 6000), index=st.integers(0, len(MCS_TABLE) - 1))
def test_a_semantic_codec_fitted_to_a_budget_never_exceeds_it(tile_uses, index):
    header = MCS_TABLE[index]
    kept = kept_for_budget(tile_uses, 225, 32, header)
    if kept:
        assert semantic_channel_uses(kept, 225, 32, header) <= tile_uses
    if kept < 225:
        assert semantic_channel_uses(kept + 1, 225, 32, header) > tile_uses


@pytest.mark.parametrize("codec", ["jpeg", "avif", "jxl"])
@pytest.mark.parametrize("snr", [0.0, 12.0])
def test_an_image_codec_fitted_to_a_budget_never_exceeds_it(tile, codec, snr):
    link = ChannelConfig("awgn", snr)
    scheme = LinkAdaptation().choose(snr, "awgn")
    for tile_uses in (400, 1500, 4000):
        transmitter = ImageTransceiver(codec, budget=TileBudget(tile_uses, scheme))
        sent = Uplink(link).send(transmitter.encode(tile))
        assert sent.channel_uses <= tile_uses and sent.mcs == scheme.index
        point = transmitter.choose(tile)
        if point is not None:  # the best point that fits, and none better fits
            assert len(point.payload) <= TileBudget(tile_uses, scheme).payload_bytes
            assert point == best_fit(codec, tile, len(point.payload))
            decoded = transmitter.decode(sent)
            assert decoded.ok and decoded.image.shape == tile.shape


def test_a_jpeg_xl_is_decoded_only_at_a_size_it_may_have_been_sent_at(tile):
    import imagecodecs

    from pathsc.codecs.image import sent_shapes

    codec = ImageTransceiver("jxl", quality=30)
    packet = codec.encode(tile)
    decoded = codec.decode(packet)
    assert decoded.ok  # the control: the tile at full size
    np.testing.assert_array_equal(decoded.image, imagecodecs.jpegxl_decode(packet.payload))
    half = sent_shapes(*tile.shape[:2])[1]
    small = imagecodecs.jpegxl_encode(np.zeros((*half, 3), np.uint8), level=30)
    assert codec.decode(packet.with_channel(payload=small)).ok  # a budget's half size
    # A size no transmitter sends, and a forged header of 4000 x 4000 px (a 48 MB image in
    # 2 kB): refused from the header, the tile lost
    for shape in ((200, 200), (4000, 4000)):
        forged = imagecodecs.jpegxl_encode(np.zeros((*shape, 3), np.uint8), level=10, effort=1)
        refused = codec.decode(packet.with_channel(payload=bytes(forged)))
        assert not refused.ok and refused.image.shape == tile.shape
    assert not codec.decode(packet.with_channel(payload=b"not a jpeg xl")).ok


def test_a_larger_budget_buys_a_better_reconstruction(tile):
    scheme = QAM16_THREE_QUARTERS
    small, large = (
        ImageTransceiver("avif", budget=TileBudget(uses, scheme)).choose(tile)
        for uses in (1500, 6000)
    )
    assert small is not None and large is not None and large.psnr_db > small.psnr_db + 1.0


def test_an_avif_that_declares_a_larger_size_is_not_decoded(tile):
    codec = ImageTransceiver("avif", quality=30)
    packet = codec.encode(tile)
    assert image_dimensions("avif", bytes(packet.payload)) == tile.shape[:2]  # the control
    data = bytearray(packet.payload)
    at = data.find(b"ispe")  # the image spatial extents: a full box, then width and height
    data[at + 8 : at + 16] = (1000).to_bytes(4, "big") + (800).to_bytes(4, "big")
    assert image_dimensions("avif", bytes(data)) == (800, 1000)
    decoded = codec.decode(packet.with_channel(payload=bytes(data)))
    assert not decoded.ok and decoded.image.shape == tile.shape
    assert codec.decode(packet).ok


def test_an_out_of_table_mcs_is_malformed():
    packet = _semantic(45)
    packet.validate()
    with pytest.raises(ValueError, match="MCS index 20 outside the table"):
        packet.with_channel(mcs=20).validate()
    assert packet.mcs == NO_MCS


def _binomial_z(a: int, b: int, n: int) -> float:
    pooled = (a + b) / (2 * n)
    spread = math.sqrt(max(pooled * (1 - pooled), 1e-12) * 2 / n)
    return abs(a - b) / n / spread


def test_the_ldpc_link_matches_sionnas_own_chain_at_two_points():
    """Reference: Sionna's BinarySource, LDPC5G encoder/decoder, QAM mapper/demapper and AWGN
    channel, block errors counted by comparing bits. Ours: CRC, our channel, CRC check. Same
    code (k = 256 with the CRC, n = 512, QPSK), 400 blocks per point in the waterfall."""
    import torch
    from sionna.phy.channel import AWGN
    from sionna.phy.fec.ldpc import LDPC5GDecoder, LDPC5GEncoder
    from sionna.phy.mapping import BinarySource, Demapper, Mapper

    torch.manual_seed(0)
    encoder = LDPC5GEncoder(256, 512, num_bits_per_symbol=2)
    decoder = LDPC5GDecoder(encoder, num_iter=20, hard_out=True)
    mapper, demapper, channel = Mapper("qam", 2), Demapper("app", "qam", 2), AWGN()
    blocks = 400

    def reference(snr_db: float) -> int:
        no = torch.tensor(10 ** (-snr_db / 10))
        bits = BinarySource(seed=int(snr_db * 10))([blocks, 256])
        decoded = decoder(demapper(channel(mapper(encoder(bits)), no), no))
        return int((decoded != bits).any(dim=1).sum())

    ours = {snr: block_error_rate(QPSK_HALF, snr, "awgn", 256, blocks)[0] for snr in (1.0, 2.0)}
    theirs = {snr: reference(snr) for snr in (1.0, 2.0)}
    for snr in (1.0, 2.0):
        assert 0 < theirs[snr] < blocks  # a point in the waterfall, not on a floor
        assert _binomial_z(ours[snr], theirs[snr], blocks) < 3.0, (snr, ours, theirs)
    # The control: 1 dB apart, the two chains' counts are told apart.
    assert _binomial_z(ours[2.0], theirs[1.0], blocks) > 3.0


def test_rate_control_finds_what_an_exhaustive_search_finds(tile):
    # The oracle: every (scale, quality) point encoded, decoded and scored.
    from pathsc.codecs.image import QUALITIES, SCALES, decode_image, encode_image, psnr_db

    def exhaustive(payload_bytes: int):
        best = None
        for scale in SCALES:
            size = (max(1, round(tile.shape[0] * scale)), max(1, round(tile.shape[1] * scale)))
            small = cv2.resize(tile, size[::-1], interpolation=cv2.INTER_AREA)
            small = tile if scale == 1.0 else small
            for quality in QUALITIES:
                payload = encode_image("jpeg", small, quality)
                decoded = decode_image("jpeg", payload, tile.shape[:2])
                if len(payload) > payload_bytes or decoded is None:
                    continue
                if decoded.shape != tile.shape:
                    decoded = cv2.resize(decoded, tile.shape[1::-1], interpolation=cv2.INTER_CUBIC)
                score = (psnr_db(decoded, tile), scale, quality)
                best = max(best, score) if best else score
        return best

    for payload_bytes in (1500, 4000, 12000):
        point = best_fit("jpeg", tile, payload_bytes)
        expected = exhaustive(payload_bytes)
        assert point is not None and expected is not None
        assert (point.scale, point.quality) == expected[1:]
        assert point.psnr_db == pytest.approx(expected[0])
    assert best_fit("jpeg", tile, 10) is None  # nothing that small decodes


def test_libjpeg_warnings_on_a_damaged_jpeg_are_counted_not_printed(capfd):
    import os

    from pathsc.codecs.image import decode_image, encode_image
    from pathsc.codecs.native_messages import NATIVE_MESSAGES, capture

    tile = (np.random.default_rng(0).random((64, 64, 3)) * 255).astype(np.uint8)
    data = encode_image("jpeg", tile, 30)
    damaged = data[: len(data) // 2] + b"\xff\xd9"  # entropy data cut short, end marker kept
    # Control: OpenCV alone prints libjpeg's warning straight to descriptor 2.
    assert cv2.imdecode(np.frombuffer(damaged, np.uint8), cv2.IMREAD_COLOR) is not None
    assert "Corrupt JPEG data: premature end of data segment" in capfd.readouterr().err
    before = NATIVE_MESSAGES["Corrupt JPEG data"]
    assert decode_image("jpeg", damaged, (64, 64)).shape == (64, 64, 3)
    assert NATIVE_MESSAGES["Corrupt JPEG data"] == before + 1
    assert capfd.readouterr().err == ""
    with capture():  # anything else written meanwhile still reaches stderr
        os.write(2, b"another thread's line\n")
    assert capfd.readouterr().err == "another thread's line\n"
