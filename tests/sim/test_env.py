import mujoco
import numpy as np
import pytest

from sim import CAMERAS, STATE_NAMES, SimError, make_env
from sim.observation import gripper_opening


@pytest.fixture(scope="module")
def camera_env():
    env = make_env("lift", cameras=("agentview", "eye_in_hand"), image_size=48, seed=3)
    yield env
    env.close()


def test_observation_images_are_top_row_first_rgb(camera_env) -> None:
    obs = camera_env.reset(3)
    raw = camera_env.raw._get_observations(force_update=True)
    for name, robosuite_name in CAMERAS.items():
        image = obs.images[name]
        assert image.shape == (48, 48, 3) and image.dtype == np.uint8
        # robosuite renders with OpenGL's bottom-row-first convention.
        np.testing.assert_array_equal(image, raw[f"{robosuite_name}_image"][::-1])


def test_state_layout_matches_names(camera_env) -> None:
    obs = camera_env.reset(3)
    state = obs.state
    assert state.shape == (len(STATE_NAMES),) and state.dtype == np.float32
    np.testing.assert_allclose(state[0:3], obs.eef_pos, atol=1e-6)
    np.testing.assert_allclose(state[3:7], obs.eef_quat, atol=1e-6)
    assert state[7] == pytest.approx(obs.gripper)
    np.testing.assert_allclose(state[8:], obs.joints, atol=1e-6)
    assert np.linalg.norm(obs.eef_quat) == pytest.approx(1.0, abs=1e-6)
    qpos = camera_env.raw.sim.data.qpos[camera_env.raw.robots[0]._ref_joint_pos_indexes]
    np.testing.assert_allclose(obs.joints, qpos, atol=1e-9)


def test_cheap_render_settings_are_the_default(camera_env) -> None:
    model = camera_env.raw.sim.model._model
    assert model.vis.quality.offsamples == 0
    assert not model.light_castshadow.any() and not model.mat_reflectance.any()
    context = camera_env.raw.sim._render_context_offscreen
    assert context.con.offWidth == 48
    assert context.scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] == 0


def test_default_render_settings_keep_robosuite_look() -> None:
    env = make_env("lift", cameras=("agentview",), image_size=48, render="default")
    try:
        assert env.raw.sim.model._model.vis.quality.offsamples > 0
        assert env.raw.sim.model._model.mat_reflectance.any()
    finally:
        env.close()


def test_reset_is_seeded_and_seeds_differ() -> None:
    env = make_env("stack", cameras=())
    try:
        env.reset(11)
        a = env.object_pos("cubeA").copy()
        first = env.sim_state()
        env.reset(12)
        b = env.object_pos("cubeA").copy()
        env.reset(11)
        np.testing.assert_array_equal(env.sim_state(), first)
        assert np.linalg.norm(a - b) > 1e-4
    finally:
        env.close()


def test_global_numpy_random_state_is_left_alone() -> None:
    env = make_env("lift", cameras=())
    try:
        np.random.seed(123)
        expected = np.random.rand()
        np.random.seed(123)
        env.reset(5)
        assert np.random.rand() == expected
    finally:
        env.close()


def test_horizon_ends_the_episode_and_sim_state_restores() -> None:
    env = make_env("lift", cameras=())
    try:
        env.reset(1)
        saved = env.sim_state()
        done = False
        for _ in range(env.task.horizon):
            _, _, done, info = env.step(np.zeros(7))
        assert done and not info["success"]
        restored = env.set_sim_state(saved)
        np.testing.assert_allclose(restored.eef_pos, env.reset(1).eef_pos, atol=1e-9)
    finally:
        env.close()


@pytest.mark.parametrize("action", [np.zeros(6), np.array([np.nan] * 7)])
def test_bad_actions_raise(action) -> None:
    env = make_env("lift", cameras=())
    try:
        env.reset(0)
        with pytest.raises(SimError):
            env.step(action)
    finally:
        env.close()


def test_bad_arguments_raise() -> None:
    with pytest.raises(SimError, match="camera"):
        make_env("lift", cameras=("frontview_typo",))
    with pytest.raises(SimError, match="image_size"):
        make_env("lift", image_size=4)


def test_gripper_opening_is_normalised() -> None:
    assert gripper_opening(np.array([0.04, -0.04])) == 1.0
    assert gripper_opening(np.array([0.0, 0.0])) == 0.0
    assert gripper_opening(np.array([0.01, -0.01])) == pytest.approx(0.25)


def test_an_episode_does_not_depend_on_the_previous_one() -> None:
    # robosuite's soft reset keeps the gripper's smoothed command; the wrapper must clear it.
    env = make_env("lift", cameras=())
    action = np.array([0.3, 0.0, 0.2, 0.1, 0.0, 0.0, 1.0])

    def rollout(seed: int) -> np.ndarray:
        env.reset(seed)
        return np.stack([env.step(action)[0].gripper_qpos for _ in range(5)])

    try:
        first = rollout(1)
        rollout(2)
        np.testing.assert_array_equal(rollout(1), first)
    finally:
        env.close()


def test_steps_without_drawing_leave_the_next_drawn_images_unchanged() -> None:
    # The evaluator draws the cameras only for the observations a chunk policy replans from;
    # the images it then sees must be the ones drawing every step gives.
    actions = np.random.default_rng(0).uniform(-1, 1, size=(17, 7))
    every = make_env("lift", cameras=("agentview", "eye_in_hand"), image_size=32, seed=5)
    lazy = make_env("lift", cameras=("agentview", "eye_in_hand"), image_size=32, seed=5)
    try:
        every.reset(5)
        lazy.reset(5)
        for step, action in enumerate(actions, start=1):
            drawn = step % 8 == 0
            full, *_ = every.step(action)
            part, *_ = lazy.step(action, render=drawn)
            np.testing.assert_array_equal(part.state, full.state)
            if drawn:
                assert sorted(part.images) == ["agentview", "eye_in_hand"]
                for name, image in full.images.items():
                    np.testing.assert_array_equal(part.images[name], image)
            else:
                assert part.images == {}
        # Resetting draws again even after a step that did not.
        assert sorted(lazy.reset(6).images) == ["agentview", "eye_in_hand"]
        np.testing.assert_array_equal(
            lazy.reset(5).images["agentview"], every.reset(5).images["agentview"]
        )
    finally:
        every.close()
        lazy.close()


def test_each_environment_draws_its_own_scene_beside_others() -> None:
    # An evaluation worker keeps one environment per task alive, and robosuite draws into
    # whichever GL context is current: the older environment must still draw its own scene,
    # and closing one must not blank the others.
    lift = make_env("lift", cameras=("agentview",), image_size=32, seed=1)
    try:
        alone = lift.reset(1).images["agentview"]
        can = make_env("pick-place-can", cameras=("agentview",), image_size=32, seed=1)
        try:
            can_image = can.reset(1).images["agentview"]
            assert np.abs(can_image.astype(int) - alone).mean() > 5  # two different scenes
            np.testing.assert_array_equal(lift.reset(1).images["agentview"], alone)
            np.testing.assert_array_equal(can.reset(1).images["agentview"], can_image)
        finally:
            can.close()
        np.testing.assert_array_equal(lift.reset(1).images["agentview"], alone)
    finally:
        lift.close()
