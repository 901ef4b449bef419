"""The vector env against the Rust it wraps: generate's samples, the spaces, the autoreset
contract, refused input, the supervisor, and the GIL released while stepping."""

import threading
import time

import gymnasium
import numpy as np
import pytest

import cloth_gpu

KW = dict(vectorization_mode="vector_entry_point", stepper="cpu")


def make(n=2, **kw):
    args = dict(KW, image_size=32, pushes=1, max_steps=5)
    args.update(kw)
    return gymnasium.make_vec(cloth_gpu.ENV_ID, num_envs=n, **args)


def test_make_vec_gives_the_documented_spaces():
    env = make(3, image_size=40, observations=("rgb", "depth", "mask"))
    assert isinstance(env, cloth_gpu.SmoothingVectorEnv)
    assert isinstance(env, gymnasium.vector.VectorEnv)
    assert env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    assert env.single_action_space.shape == (5,)
    assert env.action_space.shape == (3, 5)
    obs, info = env.reset(seed=4)
    assert obs["rgb"].shape == (3, 40, 40, 3) and obs["rgb"].dtype == np.uint8
    assert obs["depth"].shape == (3, 40, 40) and obs["depth"].dtype == np.float32
    assert obs["mask"].shape == (3, 40, 40) and set(np.unique(obs["mask"])) <= {0, 1}
    assert env.observation_space.contains(obs)
    assert info["coverage"].shape == (3,) and np.all((info["coverage"] > 0) & (info["coverage"] <= 1))
    # The camera looks down on the cloth from 0.5 m: depth is about that on the table and cloth.
    assert 0.45 < float(obs["depth"].mean()) < 0.55


def test_env_i_after_reset_is_sample_i_of_generate(crumpled):
    ds = cloth_gpu.Dataset(crumpled)
    env = make(4, image_size=48, pushes=2, observations=("rgb", "depth", "mask"))
    obs, info = env.reset(seed=21)
    assert list(info["sample_id"]) == list(ds.labels["id"])
    for i in range(4):
        assert np.array_equal(obs["rgb"][i], ds.read(i, "rgb")), f"env {i} is not sample {i}"
        assert np.array_equal(obs["mask"][i], ds.read(i, "mask"))
        # The dataset stores depth in 0.1 mm steps.
        assert np.abs(obs["depth"][i] - ds.read(i, "depth")).max() <= 0.6e-4


def test_reset_with_a_seed_is_reproducible_bit_for_bit():
    a, b = make(2, pushes=2), make(2, pushes=2)
    oa, _ = a.reset(seed=9)
    ob, _ = b.reset(seed=9)
    assert np.array_equal(oa["rgb"], ob["rgb"])
    act = np.array([[0.4, 0.4, 0.6, 0.55, 0.0], [0.5, 0.5, 0.3, 0.3, 0.015]], np.float32)
    ra, rb = a.step(act), b.step(act)
    assert np.array_equal(ra[0]["rgb"], rb[0]["rgb"]) and np.array_equal(ra[1], rb[1])
    oc, _ = a.reset(seed=10)
    assert not np.array_equal(oc["rgb"], oa["rgb"]), "another seed shows other cloths"


def test_autoreset_is_next_step():
    env = make(2, max_steps=1)
    obs0, info0 = env.reset(seed=5)
    act = np.array([[0.45, 0.45, 0.6, 0.6, 0.0]] * 2, np.float32)
    _, reward, terminated, truncated, info = env.step(act)
    assert np.all(terminated ^ truncated), "max_steps=1 ends every episode after one step"
    np.testing.assert_allclose(reward, info["coverage"] - info0["coverage"], atol=1e-6)
    assert not info["reset"].any()
    obs, reward, terminated, truncated, info = env.step(act)
    assert info["reset"].all() and not terminated.any() and not truncated.any()
    assert np.all(reward == 0) and np.all(info["steps"] == 0)
    assert list(info["sample_id"]) == [2, 3]
    wide, _ = make(4, max_steps=1).reset(seed=5)
    assert np.array_equal(obs["rgb"], wide["rgb"][2:]), "the next episodes are samples 2 and 3"


@pytest.mark.parametrize(
    "bad, words",
    [
        (np.zeros((3, 5)), "shape"),
        (np.zeros((2, 4)), "shape"),
        (np.full((2, 5), np.nan), "not finite"),
        (np.array([[0.5, 1.2, 0.5, 0.5, 0.0]] * 2), "fractions"),
        (np.array([[0.5, 0.5, 0.6, 0.6, -0.01]] * 2), "lift"),
        (np.array([["a"] * 5] * 2), "numbers"),
    ],
)
def test_bad_actions_raise_and_leave_every_env_as_it_was(bad, words):
    env = make(2)
    obs, info = env.reset(seed=2)
    with pytest.raises(ValueError, match=words):
        env.step(bad)
    assert np.array_equal(env.unwrapped.render(), obs["rgb"])
    _, _, _, _, after = env.step(np.array([[0.3, 0.3, 0.3, 0.3, 0.0]] * 2, np.float32))
    assert np.array_equal(after["coverage"], info["coverage"]) and np.all(after["steps"] == 1)


@pytest.mark.parametrize(
    "kw, words",
    [
        (dict(preset="paper2"), "preset"),
        (dict(stepper="fast"), "stepper"),
        (dict(pushes=9), "pushes"),
        (dict(observations=("rgb", "normals")), "observations"),
        (dict(max_steps=0), "max_steps"),
        (dict(success_coverage=1.5), "success_coverage"),
    ],
)
def test_bad_keywords_raise_clearly(kw, words):
    with pytest.raises(ValueError, match=words):
        make(2, **kw)


def test_an_env_may_name_the_adapter_auto_opened():
    """One adapter per process: after "auto", the adapter it opened may be asked for by name,
    the other is refused."""
    make(1).close()
    opened = {}
    for name in ("cpu", "gpu"):
        try:
            make(1, adapter=name).close()
            opened[name] = True
        except ValueError as e:
            assert "one adapter per process" in str(e)
            opened[name] = False
    assert sorted(opened.values()) == [False, True], opened


def test_expert_actions_never_lower_coverage():
    env = make(3, pushes=2, image_size=24)
    _, info = env.reset(seed=3)
    expert = env.unwrapped.expert_actions()
    assert expert.shape == (3, 5) and expert.dtype == np.float32
    assert env.action_space.contains(expert)
    _, reward, _, _, after = env.step(expert)
    assert np.all(reward >= 0), reward
    assert reward.max() > 0, f"the supervisor smoothed none of {info['coverage']}"


def test_step_releases_the_gil():
    env = make(8, image_size=24)
    env.reset(seed=1)
    act = np.tile(np.array([0.45, 0.45, 0.62, 0.62, 0.0], np.float32), (8, 1))
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    start = time.perf_counter()
    env.step(act)
    end = time.perf_counter()
    done.set()
    t.join()
    during = [x for x in ticks if start < x < end]
    # With the GIL held for the whole step the counter could not run during it.
    assert len(during) >= 5, f"{len(during)} ticks in a {end - start:.3f} s step"


def test_a_settings_file_keeps_its_own_scenes_unless_a_keyword_says_otherwise(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text('preset = "random"\npushes = 1\n[render]\nsize = 40\n')
    env = gymnasium.make_vec(cloth_gpu.ENV_ID, num_envs=1, config=str(toml), **KW)
    obs, _ = env.reset(seed=3)
    assert obs["rgb"].shape == (1, 40, 40, 3), "the file's size"
    paper = gymnasium.make_vec(cloth_gpu.ENV_ID, num_envs=1, config=str(toml), preset="paper", image_size=40, **KW)
    other, _ = paper.reset(seed=3)
    assert not np.array_equal(obs["rgb"], other["rgb"]), "the file's random scene, not the paper's"


def test_a_refused_seed_leaves_the_generator_as_it_was():
    env = make(1)
    env.reset(seed=5)
    state = env.np_random.bit_generator.state
    for bad in (-1, 2**64, True, 1.5):
        with pytest.raises(ValueError, match="seed"):
            env.reset(seed=bad)
    assert env.np_random.bit_generator.state == state
