"""Env steps per second of cloth_gpu/Smoothing-v0: one pick-and-place per env step (press, drag,
release, settle, render), every env in one call. Prints one JSON line per measurement and the CPU.

    python python/benchmarks/env_steps.py [--envs 1,16,64,256] [--steps 3] [--stepper cpu]
"""

import argparse
import json
import platform
import time

import gymnasium
import numpy as np

import cloth_gpu


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            fields = dict(l.split(":", 1) for l in f if ":" in l and l.split(":")[0].strip() in ("model name", "cpu family", "model"))
        info = {k.strip(): v.strip() for k, v in fields.items()}
        return f"{info.get('model name', '?')} (family {info.get('cpu family', '?')}, model {info.get('model', '?')})"
    except OSError:
        return platform.processor() or "unknown"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default="1,16,64,256", help="comma-separated env counts")
    p.add_argument("--steps", type=int, default=3, help="timed steps per measurement")
    p.add_argument("--size", type=int, default=128, help="image side, px")
    p.add_argument("--stepper", default="cpu", choices=["auto", "gpu", "cpu"])
    p.add_argument("--observations", default="rgb;rgb,depth,mask", help="';'-separated observation sets")
    args = p.parse_args()
    print(json.dumps({"cpu": cpu_model(), "cloth_gpu": cloth_gpu.__file__}))
    for obs_set in args.observations.split(";"):
        observations = tuple(obs_set.split(","))
        for n in [int(x) for x in args.envs.split(",")]:
            # No episode ends while timing: a restart would crumple a new cloth, not take a step.
            env = gymnasium.make_vec("cloth_gpu/Smoothing-v0", num_envs=n, vectorization_mode="vector_entry_point",
                                     image_size=args.size, observations=observations, stepper=args.stepper,
                                     max_steps=args.steps + 1, success_coverage=1.0)
            env.reset(seed=0)
            rng = np.random.default_rng(0)
            t = time.perf_counter()
            sim_s = render_s = 0.0
            for _ in range(args.steps):
                # A drag of the cloth's middle region by up to 3 cm (the cloth spans about 0.75 of the image).
                grab = rng.uniform(0.35, 0.65, (n, 2))
                drop = np.clip(grab + rng.uniform(-0.2, 0.2, (n, 2)), 0, 1)
                act = np.concatenate([grab, drop, np.zeros((n, 1))], axis=1).astype(np.float32)
                env.step(act)
                s, r = env.unwrapped._native.timing()
                sim_s, render_s = sim_s + s, render_s + r
            wall = time.perf_counter() - t
            print(json.dumps({"num_envs": n, "observations": list(observations), "image_size": args.size,
                              "stepper": env.unwrapped.stepper, "steps": args.steps, "wall_s": round(wall, 3),
                              "simulate_s": round(sim_s, 3), "render_s": round(render_s, 3),
                              "env_steps_per_s": round(n * args.steps / wall, 2)}), flush=True)
            env.close()


if __name__ == "__main__":
    main()
