"""gstereo: Guided Stereo Matching (Poggi, Pallotti, Tosi, Mattoccia, CVPR 2019).

Data flows dataset -> hints -> pipeline (SGM / network / fusion) with guidance -> disparity
-> metrics -> run record -> report. The method itself lives in :mod:`gstereo.guidance`.
"""

import os

__version__ = "0.1.0"

# GNU OpenMP (numba's SGM kernels, torch) keeps an idle worker spinning 300 000 times (several ms)
# for the next parallel region: between the SGM's kernels that spinning took the core the pair read
# ahead (gstereo.datasets.ahead) is decoded on, ~40 ms of CPU per KITTI pair. 20 000 spins (well
# under 1 ms) still catch back-to-back regions. Read by OpenMP when it loads (the first torch
# import or numba parallel kernel), so set here; a user's GOMP_SPINCOUNT / OMP_WAIT_POLICY wins.
if "GOMP_SPINCOUNT" not in os.environ and "OMP_WAIT_POLICY" not in os.environ:
    os.environ["GOMP_SPINCOUNT"] = "20000"
