"""The smoothing task as a Gymnasium 1.x vector env, every env stepped in one simulator call.

Each env holds one cloth crumpled by ``pushes`` pushes. An action is one pick-and-place, executed
as ``cloth-gpu smooth`` executes it: press (or lift, when the fifth number is above 0) at the grab
point on the table, drag to the drop point, release and let the cloth settle. The reward is the
step's coverage gain; an episode terminates at ``success_coverage`` and is truncated after
``max_steps`` steps.

Autoreset is gymnasium's next-step mode: the step after an env terminated or was truncated ignores
that env's action, starts its next episode and returns its first observation with reward 0 and
neither flag set (``info["reset"]`` is True for it).

Reproducibility: after ``reset(seed=s)`` env i shows sample i of
``cloth-gpu generate --seed s --preset P --pushes K --size H``, byte for byte; its later episodes
are samples i + N, i + 2N, ... of the same seed.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from . import _native

OBSERVATIONS = ("rgb", "depth", "mask")


class SmoothingVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` cloth-smoothing episodes stepped together.

    Keywords: ``preset`` ("paper" or "random"), ``pushes`` (1 to 4 crumpling pushes),
    ``image_size`` (px) — without ``config`` these default to "paper", 2 and 128; with one, to the
    file's own —, ``observations`` (any of "rgb", "depth", "mask"), ``max_steps``,
    ``success_coverage``, ``stepper`` ("auto", "gpu", "cpu": the same bits either way),
    ``shading`` ("flat", "smooth"; the preset's when None), ``config`` (a settings TOML as
    ``--config`` takes), ``adapter`` ("auto", "gpu", "cpu").
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        preset: str | None = None,
        pushes: int | None = None,
        image_size: int | None = None,
        observations: tuple[str, ...] | list[str] = ("rgb",),
        max_steps: int = 5,
        success_coverage: float = 0.95,
        stepper: str = "auto",
        shading: str | None = None,
        config: str | None = None,
        adapter: str = "auto",
        render_mode: str | None = None,
    ) -> None:
        observations = tuple(observations)
        unknown = [o for o in observations if o not in OBSERVATIONS]
        if unknown or not observations or "rgb" not in observations:
            raise ValueError(f"observations must include 'rgb' and be among {OBSERVATIONS}, not {observations}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', not {render_mode!r}")
        if config is None:
            # Without a settings file: two-push paper crumples at 128 px. With one, its own
            # preset, pushes and size unless given here (as `generate --config` keeps them).
            preset = "paper" if preset is None else preset
            pushes = 2 if pushes is None else pushes
            image_size = 128 if image_size is None else image_size
        for name, value in (("num_envs", num_envs), ("pushes", pushes), ("image_size", image_size), ("max_steps", max_steps)):
            if value is None and name in ("pushes", "image_size"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be a positive integer, not {value!r}")
        self._observations = observations
        self._native = _native.NativeEnv(
            int(num_envs),
            preset=preset,
            pushes=None if pushes is None else int(pushes),
            image_size=None if image_size is None else int(image_size),
            aux=("depth" in observations or "mask" in observations),
            max_steps=int(max_steps),
            success_coverage=float(success_coverage),
            stepper=stepper,
            shading=shading,
            config=config,
            adapter=adapter,
        )
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        h = int(self._native.image_size)
        single = {"rgb": spaces.Box(0, 255, (h, h, 3), np.uint8)}
        if "depth" in observations:
            single["depth"] = spaces.Box(0.0, np.inf, (h, h), np.float32)
        if "mask" in observations:
            single["mask"] = spaces.Box(0, 1, (h, h), np.uint8)
        self.single_observation_space = spaces.Dict(single)
        low = np.zeros(_native.ACTION_DIM, np.float32)
        high = np.array([1, 1, 1, 1, _native.MAX_LIFT_M], np.float32)
        self.single_action_space = spaces.Box(low, high, dtype=np.float32)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self._seeded = False

    # What the Rust side returns is one numpy array per kind, made once: no per-env copies.
    def _obs(self) -> dict[str, np.ndarray]:
        out = {"rgb": self._native.rgb()}
        if "depth" in self._observations:
            out["depth"] = self._native.depth()
        if "mask" in self._observations:
            out["mask"] = self._native.mask()
        return out

    def _info(self, reset: np.ndarray | None = None) -> dict[str, Any]:
        flags = np.array(self._native.health_flags(), dtype=object)
        info = {
            "coverage": self._native.coverage(),
            "sample_id": self._native.sample_ids(),
            "steps": self._native.steps(),
            "healthy": flags == "",
            "health_flags": flags,
        }
        if reset is not None:
            info["reset"] = reset
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Starts every env's first episode. ``seed`` None draws one from the env's generator
        (itself seeded by the first seed given, or by the OS)."""
        # Checked before anything changes, the env's generator included.
        if options:
            raise ValueError(f"reset takes no options, not {sorted(options)}")
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**64:
                raise ValueError(f"seed must be an integer in [0, 2**64), not {seed!r}")
            seed = int(seed)
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**63 - 1))
        self._native.reset(int(seed))
        self._seeded = True
        return self._obs(), self._info()

    def step(self, actions):
        """One pick-and-place per env; ``actions`` of shape (num_envs, 5) within the action space."""
        if not self._seeded:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        if a.dtype == object or not np.issubdtype(a.dtype, np.number):
            raise ValueError(f"actions must be numbers, not {a.dtype}")
        a = np.ascontiguousarray(a, dtype=np.float32)
        if a.shape != (self.num_envs, _native.ACTION_DIM):
            raise ValueError(f"actions have shape {a.shape}: expected ({self.num_envs}, {_native.ACTION_DIM})")
        reward, terminated, truncated, reset = self._native.step(a)
        return self._obs(), reward, terminated, truncated, self._info(reset)

    def expert_actions(self) -> np.ndarray:
        """The supervisor's action for every env's current state, (num_envs, 5) float32; a stop
        (grab = drop) where no action raises the coverage. Reached through ``env.unwrapped``."""
        if not self._seeded:
            raise RuntimeError("call reset() before expert_actions()")
        return self._native.expert_actions()

    def render(self):
        """Every env's current image, (num_envs, H, W, 3) uint8."""
        return self._native.rgb() if self._seeded else None

    @property
    def stepper(self) -> str:
        """Who steps the simulation once "auto" is decided: "gpu" or "cpu"."""
        return self._native.stepper
