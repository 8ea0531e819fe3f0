image: env1_explored.pgm
mode: trinary
resolution: 0.1
origin:
- -15.100000000000001
- -13.4
- 0.0
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
