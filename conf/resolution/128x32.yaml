# Training resolution (width x height). DispNet takes any multiple of 32; its deeper skips are matched by size.
width: 128
height: 32
