"""Judging trained networks: classic same-time baselines, evaluation on a split, run times at
768 x 512, and the Table 1 report."""
