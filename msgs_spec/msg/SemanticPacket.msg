# One UAV's encoded tile for one epoch, as sent on the uplink and as received by the UGV.
std_msgs/Header header

uint16 uav_id
uint32 epoch
# Transceiver that produced the packet: path_sc, deit_sc, mae_sc or jpeg.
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

# Row-major indices of the transmitted tokens (side information, delivered error-free).
uint16[] kept_indices
# Real values per kept token; symbols holds len(kept_indices) * symbol_dim reals,
# i.e. complex channel symbols with real and imaginary parts interleaved.
uint16 symbol_dim
float32[] symbols
# Bytes of a digital codec (JPEG); empty for semantic codecs.
uint8[] payload
# What this packet costs on the air, side information included.
uint32 payload_bits

# Filled by the channel node.
float32 snr_db
string channel_model
# Magnitude of the block-fading coefficient |h| (1 for AWGN, mean |h| for fast fading).
float32 fading_gain
float32 airtime_s
bool erased
