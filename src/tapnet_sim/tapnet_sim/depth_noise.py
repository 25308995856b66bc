"""Seeded depth-sensor noise: axial Gaussian noise growing with range squared, and random dropout.

The model is `DepthNoiseConfig`'s: z_noisy = z + N(0, (sigma0 + k z^2)^2), and a fraction `dropout` of the
valid pixels reads NaN. Pixels that were NaN (no return) stay NaN.
"""
import numpy as np

from tapnet_sim.config import DepthNoiseConfig


def noisy_depth(depth_m: np.ndarray, noise: DepthNoiseConfig, rng: np.random.Generator) -> np.ndarray:
    """(H, W) float32 metres along the optical axis to a noisy copy of the same shape and dtype."""
    sigma = noise.sigma0_m + noise.k_per_m * np.square(depth_m)
    noisy = depth_m + rng.standard_normal(depth_m.shape) * np.nan_to_num(sigma)
    noisy[rng.random(depth_m.shape) < noise.dropout] = np.nan
    return noisy.astype(np.float32)
