"""cloth-gpu from Python: a natively batched Gymnasium vector env for cloth smoothing and a reader
for the datasets ``cloth-gpu generate`` writes.

    import gymnasium, cloth_gpu
    envs = gymnasium.make_vec("cloth_gpu/Smoothing-v0", num_envs=64,
                              vectorization_mode="vector_entry_point", image_size=128)
    obs, info = envs.reset(seed=0)
    obs, reward, terminated, truncated, info = envs.step(envs.unwrapped.expert_actions())
"""

from ._native import ACTION_DIM, DEPTH_UNIT_M, MAX_LIFT_M, read_png
from .dataset import Dataset
from .vector_env import SmoothingVectorEnv

__all__ = ["ACTION_DIM", "DEPTH_UNIT_M", "MAX_LIFT_M", "Dataset", "SmoothingVectorEnv", "read_png"]

ENV_ID = "cloth_gpu/Smoothing-v0"


def _register() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        # Vector only: one cloth per process is what this package exists to avoid.
        gymnasium.register(id=ENV_ID, vector_entry_point="cloth_gpu.vector_env:SmoothingVectorEnv")


_register()
