# An office floor as map_server serves it: a 26 m corridor, two side corridors and a room
# (0.1 m cells; 254 free, 0 occupied, 205 unknown). configs/families/office_map.toml draws worlds on it.
image: office.pgm
resolution: 0.1
origin: [0.0, 0.0, 0.0]
occupied_thresh: 0.65
free_thresh: 0.196
negate: 0
mode: trinary
