"""Synthetic single-cable contacts (no simulator): delta_tau from a static contact model.

A contact pushes cable c aside at a fraction of its length from the anchor, so its real
direction u_cr differs from the desired u_cd (U_r != U_d, eq. 11-12) and its tension rises by
`rise_n`. The platform settles by a small twist dx of the elastic cables (stiffness ES / l_i):
the other cables change by dtau_i = -(ES / l_i) w_i^T dx, and the wrench balance
W_r (tau_d + dtau) = W_d tau_d fixes dx. Gaussian sensor noise is added on top.
"""

import numpy as np


def contact_residuals(geometry, position: np.ndarray, es_n: np.ndarray, tau_d: np.ndarray,
                      cable: int, depth_m: float, fraction: float, direction: np.ndarray,
                      rise_n: float, noise_n: float, rng: np.random.Generator) -> np.ndarray:
    """delta_tau (8,) [N] for a push on `cable` (0-based).

    geometry: `CableGeometry` at platform `position` (3,) [m]; es_n (8,) [N] axial stiffness;
    tau_d (8,) [N]; push of `depth_m` [m] at `fraction` of the cable length from the anchor, in
    `direction` (world; its component along the cable is removed); `rise_n` [N] the tension
    rise of the pushed cable; Gaussian sensor noise of std `noise_n` [N].
    """
    u_d = geometry.unit[:, cable]
    anchor = geometry.anchors_world[cable]
    side = direction - (direction @ u_d) * u_d
    side /= np.linalg.norm(side)
    contact = anchor + fraction * geometry.lengths[cable] * u_d + depth_m * side
    u_r = (contact - anchor) / np.linalg.norm(contact - anchor)
    w_real = np.concatenate([u_r, np.cross(anchor - position, u_r)])
    others = np.arange(8) != cable
    w_others = geometry.wrench[:, others]
    stiffness = es_n[others] / geometry.lengths[others]
    platform_stiffness = (w_others * stiffness) @ w_others.T
    load = w_real * rise_n + (w_real - geometry.wrench[:, cable]) * tau_d[cable]
    twist = np.linalg.solve(platform_stiffness, load)
    dtau = np.zeros(8)
    dtau[others] = -stiffness * (w_others.T @ twist)
    dtau[cable] = rise_n
    return dtau + rng.normal(0.0, noise_n, 8)
