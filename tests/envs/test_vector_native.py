"""The native vector env of SpeedAdvisory-v1 (railwind.envs.vector) and its SB3 adapter.

Expected values come from the single env: each env of the vector must give the same bits as an
independent ``gymnasium.make("railwind/SpeedAdvisory-v1")`` with the same config and seed,
stepped with Gymnasium's NEXT_STEP autoreset by hand (the batched kernel's lanes are
bit-identical to ``Simulator.advance``). Autoreset and space checks follow gymnasium's own tests
of ``CartPoleVectorEnv`` (tests/envs/test_env_implementation.py, tests/vector/).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import railwind.envs  # noqa: F401  (registers the ids)
from railwind.envs.vector import SpeedAdvisoryV1VectorEnv
from railwind.errors import ParameterError

ID = "railwind/SpeedAdvisory-v1"
OBS = ("kinematics", "route_preview", "anemometer", "forecast", "load")  # the same space at every level
COMMON = {"time_limit_s": 5.0, "observations": OBS}  # 5 steps of 1 s: autoreset inside the run
# mixed levels and winds; env 0 holds from 20 km/h, so its last step is not integrated (v < V_min)
PER_ENV = [
    {"level": 0, "wind_speed_ms": 4.0, "initial_speed_kmh": 20.0},
    {"level": 1, "wind_speed_ms": 14.0},
    {"level": 2},
    {"level": 1, "load": "loaded", "wind_climate": "uniform"},
]
N_STEPS = 13


def _actions(rng: np.random.Generator) -> np.ndarray:
    a = rng.uniform(-0.85, 1.0, (len(PER_ENV), 1)).astype(np.float32)
    a[0] = -1.0  # hold
    return a


def _reference(seed: int) -> list[tuple]:
    """N independent single envs under NEXT_STEP autoreset: (obs, reward, term, trunc, info)."""
    envs = [gym.make(ID, **COMMON, **kw) for kw in PER_ENV]
    first = [e.reset(seed=seed + i) for i, e in enumerate(envs)]
    rng, done, out = np.random.default_rng(seed), [False] * len(envs), []
    for _ in range(N_STEPS):
        acts, row = _actions(rng), []
        for i, e in enumerate(envs):
            if done[i]:
                obs, info = e.reset()
                row.append((obs, 0.0, False, False, info))
            else:
                row.append(e.step(acts[i]))
            done[i] = row[-1][2] or row[-1][3]
        out.append(row)
    return first, out


@pytest.fixture(scope="module")
def reference():
    return _reference(7)


@pytest.fixture(scope="module")
def native_run():
    venv = gym.make_vec(
        ID, num_envs=len(PER_ENV), vectorization_mode="vector_entry_point", per_env=PER_ENV, **COMMON
    )
    first = venv.reset(seed=7)
    rng, out = np.random.default_rng(7), []
    for _ in range(N_STEPS):
        out.append(venv.step(_actions(rng)))
    return venv, first, out


def test_make_vec_builds_the_native_env(native_run):
    venv = native_run[0]
    assert isinstance(venv.unwrapped, SpeedAdvisoryV1VectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    single = gym.make(ID, **COMMON)
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.observation_space == batch_space(single.observation_space, len(PER_ENV))
    assert venv.action_space == batch_space(single.action_space, len(PER_ENV))
    assert venv.action_space.sample().shape == (len(PER_ENV), 1)


def test_lanes_equal_independent_envs_bit_for_bit(reference, native_run):
    ref_first, ref = reference
    _, (obs0, info0), out = native_run
    assert np.array_equal(obs0, np.stack([o for o, _ in ref_first]))
    assert list(info0["wind_mean_ms"]) == [i["wind_mean_ms"] for _, i in ref_first]
    ended = held = 0
    for (obs, rew, term, trunc, info), row in zip(out, ref, strict=True):
        assert obs.dtype == np.float32 and obs in native_run[0].observation_space
        assert np.array_equal(obs, np.stack([r[0] for r in row]))
        assert np.array_equal(rew, [r[1] for r in row])
        assert np.array_equal(term, [r[2] for r in row]) and np.array_equal(trunc, [r[3] for r in row])
        for key in ("cost", "derailment_quotient", "offload_factor", "t_s", "s_m", "speed_kmh"):
            assert np.array_equal(info[key], [r[4][key] for r in row]), key
        assert list(info["outcome"]) == [r[4]["outcome"] for r in row]
        ended += int((term | trunc).sum())
        held += int(info["outcome"][0] == "held")
    # the run covers episode ends (then autoresets) and env 0's un-integrated stop
    assert ended >= 4 and held >= 1
    assert set(out[-1][4]["level"]) == {0, 1, 2}


def test_next_step_autoreset_semantics(native_run):
    """As gymnasium's CartPoleVectorEnv tests: the step after an end resets that env (reward 0,
    not terminated or truncated), and its reset observation starts a new episode (t = 0)."""
    _, _, out = native_run
    for prev, cur in zip(out[:-1], out[1:], strict=False):
        ended = prev[2] | prev[3]
        assert np.all(cur[1][ended] == 0.0)
        assert not cur[2][ended].any() and not cur[3][ended].any()
        assert np.all(cur[4]["t_s"][ended] == 0.0) and np.all(cur[4]["t_s"][~ended] > 0.0)


def test_same_step_autoreset_and_action_ignored_at_reset():
    kw = {"time_limit_s": 2.0, "wind_speed_ms": 8.0, "level": 0}
    nxt = SpeedAdvisoryV1VectorEnv(2, **kw)
    same = SpeedAdvisoryV1VectorEnv(2, autoreset_mode="same_step", **kw)
    nxt.reset(seed=[5, 9])
    same.reset(seed=[5, 9])
    a = np.zeros((2, 1), np.float32)
    nxt.step(a)
    same.step(a)
    last = nxt.step(a)
    done = same.step(a)
    assert last[3].all() and done[3].all()  # truncated at the time limit
    for i in range(2):
        assert np.array_equal(done[4]["final_obs"][i], last[0][i])
        assert done[4]["final_info"]["outcome"][i] == "time_limit"
    reset = nxt.step(np.ones((2, 1), np.float32))  # the action of a resetting env is ignored
    assert np.array_equal(reset[0], done[0]) and np.all(reset[4]["t_s"] == 0.0)


def test_seeds_and_reset_mask():
    venv = SpeedAdvisoryV1VectorEnv(3, level=1)
    obs_int, info_int = venv.reset(seed=11)
    obs_list, info_list = venv.reset(seed=[11, 12, 13])
    assert np.array_equal(obs_int, obs_list)
    assert len(set(info_int["wind_mean_ms"])) == 3  # per-env streams
    mask = np.array([False, True, False])
    obs_m, info_m = venv.reset(seed=[None, 11, None], options={"reset_mask": mask})
    assert np.array_equal(obs_m[1], obs_list[0]) and np.array_equal(obs_m[[0, 2]], obs_list[[0, 2]])
    assert list(info_m["_wind_mean_ms"]) == [False, True, False]
    with pytest.raises(ParameterError, match="seed"):
        venv.reset(seed=[1, 2])


def test_bad_arguments():
    with pytest.raises(ParameterError, match="num_envs"):
        SpeedAdvisoryV1VectorEnv(0)
    with pytest.raises(TypeError, match="got an unexpected keyword argument 'levle'"):
        SpeedAdvisoryV1VectorEnv(2, levle=1)
    with pytest.raises(ParameterError, match="control_dt_s"):
        SpeedAdvisoryV1VectorEnv(2, per_env=[{}, {"control_dt_s": 0.5}])
    with pytest.raises(ParameterError, match="observation space"):
        SpeedAdvisoryV1VectorEnv(2, per_env=[{"level": 0}, {"level": 1}])
    with pytest.raises(ParameterError, match="threads"):
        SpeedAdvisoryV1VectorEnv(1, threads=0)
    with pytest.raises(ParameterError, match="autoreset_mode"):
        SpeedAdvisoryV1VectorEnv(1, autoreset_mode="sometimes")


def test_sb3_adapter_ppo_smoke():
    """SB3 autoreset (reset obs returned, ``terminal_observation`` in info) and a short PPO run."""
    from stable_baselines3 import PPO

    from railwind.envs.sb3_vec import make_sb3_vec_env

    # a 0.1 s control step (200 RK4 steps) keeps the run short
    venv = make_sb3_vec_env(2, seed=3, control_dt_s=0.1, time_limit_s=0.3, level=0, wind_speed_ms=6.0)
    obs = venv.reset()
    assert obs.shape == (2, venv.observation_space.shape[0])
    for _ in range(3):
        venv.step_async(np.zeros((2, 1), np.float32))
        obs, rew, dones, infos = venv.step_wait()
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["terminal_observation"].shape == obs[0].shape for i in infos)
    assert np.all(obs[:, 4] == 0.0)  # the returned obs is the reset one: time fraction 0
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    venv.close()


def test_batched_infos_equal_gymnasium_add_info():
    """The one-pass info batching (vector._batched_info) against gymnasium's own
    VectorEnv._add_info env by env: the same keys in the same order, dtypes and values; and it
    declines (None) where _add_info has other rules."""
    from gymnasium.vector import VectorEnv

    from railwind.envs.vector import _batched_info

    rows = [
        {"cost": 0.5 * i, "steps": i, "ok": i % 2 == 0, "outcome": f"o{i}", "f32": np.float32(i / 3), "m": 1}
        for i in range(3)
    ]
    rows[1]["m"] = 2.0  # an int key meeting a float: gymnasium would truncate it, so decline
    assert _batched_info(rows) is None
    rows[1]["m"] = 2

    class _V(VectorEnv):
        num_envs = 3

    ref: dict = {}
    for i, r in enumerate(rows):
        ref = _V()._add_info(ref, r, i)
    out = _batched_info(rows)
    assert list(out) == list(ref)
    for k, v in ref.items():
        assert out[k].dtype == v.dtype and list(out[k]) == list(v), k
    assert _batched_info([{"a": np.zeros(2)}, {"a": np.ones(2)}]) is None
    assert _batched_info([{"a": {"b": 1}}, {"a": {"b": 2}}]) is None
    assert _batched_info([{"a": "x"}, {"a": 1.0}]) is None
