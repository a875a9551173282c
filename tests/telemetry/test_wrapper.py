"""RecordRerun: which episodes are written, what each frame holds, decimation, genericity."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from railwind.errors import ParameterError
from railwind.physics import dofs
from railwind.physics.equations import W_P, W_Q
from railwind.physics.irregularities import generate_irregularities
from railwind.physics.params import preset, switch_preset
from railwind.physics.simulator import Simulator, WindInput
from railwind.telemetry import RecordRerun
from railwind.telemetry import geometry as geo
from railwind.telemetry.wrapper import capped_cubic_schedule

from ._rrd import load

SCALAR = "Scalars:scalars"
R_M, CANT = 6250.0, 0.0873


class StubSpeedEnv(gym.Env):
    """A minimal speed-advisory env: one action scales the speed, 20 RK4 steps per env step.

    It keeps a physics Simulator as ``self.sim`` (the wrapper finds it) and puts wheel forces,
    aero and named reward terms in ``info``, as the contract in railwind.telemetry.wrapper asks.
    """

    metadata = {"render_modes": []}
    dt = 0.01  # [s] control step

    def __init__(self, n_steps: int = 12, s0_m: float = 0.0, level: str = "low"):
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.n_steps = n_steps
        self.radius_m, self.cant_rad = R_M, CANT
        self.s0_m = s0_m  # [m] start of the car on the track
        self.level = level

    def _obs(self):
        return np.array([self.speed_ms, self.sim.x[dofs.index("c.phi")]])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        prof = generate_irregularities(self.level, self.np_random, 400.0)
        self.sim = Simulator(preset(), switch_preset("physical"), 5e-4, prof)
        self.sim.wind = WindInput.steady(15.0, 90.0)
        self.speed_ms = 30.0
        self.sim.x = self.sim.equilibrium(self.speed_ms, 1.0 / R_M, CANT)
        self.sim.s_m = self.s0_m
        self.k = 0
        return self._obs(), {}

    def step(self, action):
        self.speed_ms = 30.0 + 5.0 * float(np.asarray(action).ravel()[0])
        chunk = self.sim.advance(20, self.speed_ms, 1.0 / R_M, CANT)
        self.k += 1
        P, Q = chunk.wheel[-1, W_P], chunk.wheel[-1, W_Q]
        terms = {"progress": self.speed_ms / 30.0, "safety": -float(np.max(np.abs(Q / P)))}
        info = {
            "P_N": P,
            "Q_N": Q,
            "aero": chunk.aero[-1],
            "speed_ms": self.speed_ms,
            "wind_angle_deg": 90.0,
            "reward_terms": terms,
            "cost": 0.0,
            "episode_cost": 0.0,
            "outcome": "running",
        }
        return self._obs(), sum(terms.values()), False, self.k >= self.n_steps, info


def _run(env, episodes, seed=0):
    log = []
    for e in range(episodes):
        obs, _ = env.reset(seed=seed + e)
        steps = []
        done = False
        while not done:
            a = np.array([0.5 * math.sin(len(steps))], np.float32)
            obs, r, term, trunc, info = env.step(a)
            steps.append((a, r, info, env.unwrapped.sim.x.copy(), env.unwrapped.sim.t_s))
            done = term or trunc
        log.append(steps)
    env.close()
    return log


def test_episode_trigger_picks_the_files(tmp_path):
    env = RecordRerun(StubSpeedEnv(4), tmp_path, episode_trigger=lambda e: e % 2 == 0)
    _run(env, 5)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [f"railwind-episode-{i}.rrd" for i in (0, 2, 4)]
    assert env.recorded_paths == [tmp_path / n for n in names]


def test_default_trigger_is_the_capped_cubic_schedule():
    assert [e for e in range(2000) if capped_cubic_schedule(e)] == [
        *(k**3 for k in range(10)),
        1000,
    ]


def test_frames_hold_the_simulator_state_info_terms_and_actions(tmp_path):
    env = RecordRerun(StubSpeedEnv(12), tmp_path, episode_trigger=lambda e: True)
    (steps,) = _run(env, 1)
    e = load(tmp_path / "railwind-episode-0.rrd")
    # reset frame + 12 steps, on both timelines
    np.testing.assert_array_equal(e["vehicle/car"].times["step"], np.arange(13))
    t = e["dofs/c.phi"].seconds()
    np.testing.assert_allclose(t, np.arange(13) * 0.01, atol=1e-9)
    np.testing.assert_allclose(t[1:], [s[4] for s in steps], atol=1e-9)
    # the DOFs are the simulator's state after each step, read by name
    x = np.array([s[3] for s in steps])
    for name in ("c.phi", "w11.y", "t2.psi"):
        np.testing.assert_array_equal(e[f"dofs/{name}"].values(SCALAR)[1:], x[:, dofs.index(name)])
    # info terms, reward and action
    progress = e["env/info/reward_terms/progress"].values(SCALAR)
    np.testing.assert_allclose(progress[1:], [s[2]["reward_terms"]["progress"] for s in steps])
    reward = e["env/reward"].values(SCALAR)
    assert math.isnan(reward[0])
    np.testing.assert_allclose(reward[1:], [s[1] for s in steps])
    np.testing.assert_allclose(e["env/action/0"].values(SCALAR)[1:], [s[0][0] for s in steps], rtol=1e-7)
    assert "env/info/cost" in e and "env/info/outcome" not in e  # strings are not series
    # wheel forces and indices from info; speed from info
    grey = e["vehicle/wheelset/w11/wheel/L"].values("Boxes3D:colors")[0]
    assert grey == 0x808080FF  # the reset frame has no wheel forces: no colour, not "lifted"
    P = np.array([s[2]["P_N"] for s in steps])
    np.testing.assert_array_equal(e["forces/P/w21R"].values(SCALAR)[1:], P[:, 5])
    speed = e["motion/speed_kmh"].values(SCALAR)
    np.testing.assert_allclose(speed[1:], [3.6 * s[2]["speed_ms"] for s in steps])
    # arc length from the simulator, and the curve/cant from the env's attributes
    s_m = e["motion/s_m"].values(SCALAR)
    assert s_m[-1] == pytest.approx(env.unwrapped.sim.s_m)
    assert "indices/qp/w11L" in e and "wind/arrow" in e and "track/rail/L" in e
    assert "episode 0" in e["summary"].static["TextDocument:text"][0]


def test_decimate_and_max_steps(tmp_path):
    env = RecordRerun(StubSpeedEnv(12), tmp_path, episode_trigger=lambda e: True, decimate=5)
    _run(env, 1)
    e = load(tmp_path / "railwind-episode-0.rrd")
    np.testing.assert_array_equal(e["vehicle/car"].times["step"], [0, 5, 10, 12])
    env = RecordRerun(StubSpeedEnv(12), tmp_path / "cap", episode_trigger=lambda e: True, max_steps=3)
    _run(env, 1)
    e = load(tmp_path / "cap" / "railwind-episode-0.rrd")
    np.testing.assert_array_equal(e["dofs/c.y"].times["step"], [0, 1, 2, 3])


class _LeftCurve:
    """Duck-typed route: tangent to 20 m, a 40 m transition, then a left-hand R = 300 m curve."""

    def sample(self, s):
        s = np.asarray(s, dtype=np.float64)
        ramp = np.clip((s - 20.0) / 40.0, 0.0, 1.0)
        return -ramp / 300.0, -0.05 * ramp


def test_track_follows_the_env_route(tmp_path):
    stub = StubSpeedEnv(30, s0_m=60.0, level="none")  # the drawing only; the stub's physics stays on R_M
    stub.route = _LeftCurve()
    env = RecordRerun(stub, tmp_path, episode_trigger=lambda e: True)
    _run(env, 1)
    e = load(tmp_path / "railwind-episode-0.rrd")
    s_car = e["motion/s_m"].values(SCALAR)
    assert s_car[-1] > 65.0  # into the curve
    grid = np.arange(-40.0, s_car[-1] + 40.0, 1.0)
    track = geo.Track.sampled(grid, *_LeftCurve().sample(grid))
    q_dofs = np.stack([e[f"dofs/{n}"].values(SCALAR) for n in dofs.DOF_NAMES], axis=1)
    x = np.hstack([q_dofs, np.zeros_like(q_dofs)])  # rates are not drawn
    tr, _ = geo.body_poses("c", x, s_car, stub.sim.params, track, exaggeration=10.0)
    np.testing.assert_allclose(e["vehicle/car"].values("Transform3D:translation"), tr, atol=1e-3)
    assert tr[-1, 1] > 1.0  # a left-hand curve turns towards +y
    # the left-hand curve's cant raises the right rail: on the curve the R rail is above the L
    rl = np.asarray(e["track/rail/L"].static["LineStrips3D:strips"][0])
    rr_ = np.asarray(e["track/rail/R"].static["LineStrips3D:strips"][0])
    assert rr_[-1, 2] - rl[-1, 2] == pytest.approx(2 * 0.7175 * math.sin(0.05), abs=0.02)


def test_generic_env_without_railwind_parts(tmp_path):
    env = RecordRerun(gym.make("CartPole-v1"), tmp_path, episode_trigger=lambda e: True, record_obs=True)
    env.reset(seed=1)
    for _ in range(5):
        env.step(env.action_space.sample())
    env.close()  # writes the unfinished episode
    e = load(tmp_path / "railwind-episode-0.rrd")
    assert "vehicle/car" not in e and "env/reward" in e and "env/obs/3" in e
    np.testing.assert_array_equal(e["env/reward"].times["step"], np.arange(6))
    # CartPole's dt (0.02 s) gives the time axis
    np.testing.assert_allclose(e["env/reward"].seconds(), np.arange(6) * 0.02, atol=1e-9)


def test_registered_speed_advisory_env_if_present(tmp_path):
    try:
        import railwind.envs  # noqa: F401

        env = gym.make("railwind/SpeedAdvisory-v0")
    except Exception as exc:  # the env is built by another issue
        pytest.skip(f"railwind/SpeedAdvisory-v0 not available: {exc}")
    env = RecordRerun(env, tmp_path, episode_trigger=lambda e: True)
    env.reset(seed=0)
    infos = []
    for _ in range(40):
        _, _, term, trunc, info = env.step(np.array([1.0], np.float32))
        infos.append(info)
        if term or trunc:
            break
    sim = env.unwrapped.sim
    route = env.unwrapped.route
    env.close()
    e = load(env.recorded_paths[0])
    # the simulator inside the env gives the 3D vehicle and the DOFs
    assert {"vehicle/car", "track/rail/L", "wind/arrow", "dofs/c.phi"} <= set(e)
    np.testing.assert_array_equal(e["dofs/w22.psi"].values(SCALAR)[-1], sim.x[dofs.index("w22.psi")])
    # the env's worst-wheel indices are plotted against the limits
    qp = e["indices/qp/worst"].values(SCALAR)
    np.testing.assert_allclose(qp[1:], [i["derailment_quotient"] for i in infos])
    assert "indices/qp/limit" in e
    # the drawn track follows the route: the car's heading in the world is the route's heading
    q = e["vehicle/car"].values("Transform3D:quaternion")[-1]
    s_car = e["motion/s_m"].values(SCALAR)[-1]
    heading = route.at(s_car)[3]
    yaw = 2 * math.atan2(q[2], q[3])  # small roll/pitch: the yaw part of the quaternion
    assert abs(yaw - heading) < 10 * 0.01 + 1e-3  # exaggerated car yaw |psi| < 1 mrad x 10


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        (dict(decimate=0), ParameterError, "decimate=0"),
        (dict(decimate=1.5), ParameterError, "decimate=1.5"),
        (dict(max_steps=0), ParameterError, "max_steps=0"),
        (dict(episode_trigger=3), TypeError, "episode_trigger=3"),
    ],
)
def test_bad_arguments(tmp_path, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        RecordRerun(StubSpeedEnv(), tmp_path, **kwargs)
