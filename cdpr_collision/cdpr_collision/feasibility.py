"""Release feasibility (beyond the paper): how low can one cable's tension go at a pose?"""

import numpy as np
from scipy.optimize import linprog


def least_feasible_tension(wrench: np.ndarray, w_ext: np.ndarray, cable: int,
                           lower: np.ndarray, upper: np.ndarray) -> float | None:
    """Smallest tau_cable [N] with W tau = w_ext and lower <= tau <= upper (LP, HiGHS).

    wrench (6, 8) W at the pose; w_ext (6,) the wrench the cables must supply (IDM, eq. 4);
    cable 0-based; lower, upper (8,) [N]. None when no tension distribution exists at all.
    """
    cost = np.zeros(wrench.shape[1])
    cost[cable] = 1.0
    result = linprog(cost, A_eq=wrench, b_eq=w_ext, bounds=np.column_stack([lower, upper]),
                     method='highs')
    if result.status != 0:
        return None
    return float(result.x[cable])
