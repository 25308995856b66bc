"""TAP-Net++ packing policy (paper sec. 3.2, 4): the TAP environment, stability, generators, metrics, benchmark, baselines, training."""
