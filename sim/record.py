"""Run scripted experts with cameras and keep the successful episodes as `RecordedEpisode`s."""

from __future__ import annotations

import numpy as np

from sim.env import CONTROL_FREQ, SimEnv
from sim.episode import RecordedEpisode
from sim.experts import Expert, make_expert
from sim.observation import CAMERAS


def record_episode(
    env: SimEnv, seed: int, expert: Expert | None = None
) -> RecordedEpisode | None:
    """One expert episode from the initial state of `seed`; None when the expert fails.

    The episode ends on the task's success check (or its horizon); row t of the result pairs
    the observation before action t with that action, as LIBERO and robomimic store demos.
    expert: a fresh expert for the task (default: the robosuite suite's, `make_expert`).
    """
    task = env.task
    expert = expert or make_expert(task.id)
    obs = env.reset(seed)
    expert.reset(env, obs, np.random.default_rng(seed))
    frames: list = []
    states: list[np.ndarray] = []
    actions: list[np.ndarray] = []
    rewards: list[float] = []
    phases: list[str] = []
    success = False
    for _ in range(task.horizon):
        states.append(env.sim_state())
        action, phase = expert.act(env, obs)
        frames.append(obs)
        next_obs, reward, done, info = env.step(action)
        actions.append(np.clip(action, -1.0, 1.0))
        rewards.append(reward)
        phases.append(phase)
        obs = next_obs
        if done:
            success = bool(info["success"])
            break
    if not success:
        return None
    dones = np.zeros(len(frames), dtype=np.uint8)
    dones[-1] = 1
    return RecordedEpisode(
        task=task.id,
        instruction=task.instruction,
        env_name=task.env_name,
        seed=seed,
        control_freq=CONTROL_FREQ,
        images={cam: np.stack([f.images[cam] for f in frames]) for cam in env.cameras},
        eef_pos=np.stack([f.eef_pos for f in frames]),
        eef_quat=np.stack([f.eef_quat for f in frames]),
        gripper_qpos=np.stack([f.gripper_qpos for f in frames]),
        joints=np.stack([f.joints for f in frames]),
        gripper=np.array([f.gripper for f in frames], dtype=np.float64),
        actions=np.stack(actions),
        rewards=np.array(rewards, dtype=np.float64),
        dones=dones,
        states=np.stack(states),
        phases=tuple(phases),
        model_xml=env.model_xml(),
        objects=np.stack([f.objects for f in frames]) if env.state_mode != "robot" else None,
        env_kwargs={
            "robots": "Panda",
            "controller": "OSC_POSE",
            "control_freq": CONTROL_FREQ,
            # robosuite's camera names, so that `env_args` rebuilds the environment as LIBERO does
            "camera_names": [CAMERAS[cam] for cam in env.cameras],
            "camera_heights": env.image_size,
            "camera_widths": env.image_size,
            **env.task.env_kwargs,
        },
    )

