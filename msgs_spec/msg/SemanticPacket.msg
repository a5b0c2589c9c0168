# One UAV's encoded tile for one epoch, as sent on the uplink and as received by the UGV.
# header.stamp: the tile's capture time; header.frame_id: uav_<k>/camera_optical_frame, the
# camera that took it (pathsc_ros.frames).
std_msgs/Header header

uint16 uav_id
uint32 epoch
# Transceiver that produced the packet: path_sc, deit_sc, mae_sc, jpeg or avif.
string codec
# Keep ratio the tile was encoded with (fraction of tokens transmitted).
float32 delta

# Tile geometry: position in the map's tile grid and size in pixels.
uint16 tile_row
uint16 tile_col
uint16 tile_height
uint16 tile_width
# Token grid of the semantic encoder (rows x cols patches); 0 for digital codecs.
uint16 token_rows
uint16 token_cols

# Row-major indices of the transmitted tokens (side information: sent digitally, coded with
# the packet's MCS; the packet is lost when it fails its CRC).
uint16[] kept_indices
# Real values per kept token; symbols holds len(kept_indices) * symbol_dim reals,
# i.e. complex channel symbols with real and imaginary parts interleaved.
uint16 symbol_dim
float32[] symbols
# Bytes of a digital codec (JPEG, AVIF); empty for semantic codecs.
uint8[] payload
# The UAV's obstacle hint (pathsc.traversability.hints): one bit per traversability cell it
# owns, blocked or not on its own capture, run-length coded; sent with the side information.
# Empty: no hint.
uint8[] obstacle_hint
# Data volume: bits of the symbols at their quantisation, or of the payload (Table I). Not the
# airtime of analog symbols: channel_uses is.
uint32 payload_bits
# Index into pathsc.digital.mcs.MCS_TABLE of the packet's digital part (255: none yet, the
# link chooses; set by a transmitter that fits a channel-use budget).
uint8 mcs

# Filled by the channel node.
float32 snr_db
string channel_model
# Magnitude of the block-fading coefficient |h| (1 for AWGN, mean |h| for fast fading).
float32 fading_gain
# Complex channel uses on the air, side information included (analog symbols: two reals per
# use; coded bits: LDPC blocks at the MCS's rate and modulation); airtime = uses / bandwidth.
uint32 channel_uses
float32 airtime_s
bool erased
