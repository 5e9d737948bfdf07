"""Reference values with known answers, shared by the tests: the paper's tables."""

import numpy as np

#: Table I: anchor points A_i in the base frame [m].
PAPER_ANCHORS = np.array(
    [[0.0, 1.827, 0.0], [0.0, 0.0, 0.0], [1.886, 0.936, 1.713], [0.0, 0.866, 1.994]]
)
#: Table II: initial cable lengths rho_i0 [m].
PAPER_INITIAL_LENGTHS = np.array([1.241, 0.977, 1.528, 1.242])
#: Eq. (7): least number of calibration poses for m = 4 cables.
PAPER_MIN_POSES_M4 = 10
#: Section III: condition number of H "approximately 1e3 for n > 15".
PAPER_CONDITION_NUMBER = 1e3
