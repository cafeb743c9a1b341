"""--images second pass: frames rendered from stored states, upright, obs/next_obs consistent."""

import h5py
import numpy as np
import pytest

from lerobot_fork.sim.robomimic_file import write_demo
from lerobot_fork.sim.robosuite_can import lowdim_obs, make_can_env, reset_to, sim_state

STEPS = 3


@pytest.mark.slow
def test_add_images_renders_both_cameras_from_the_states(tmp_path):
    from lerobot_fork.sim.render import add_images, image_key

    env = make_can_env()
    np.random.seed(0)
    env.reset()
    xml = env.sim.model.get_xml()
    obs = [lowdim_obs(reset_to(env, sim_state(env)))]
    states, actions = [], []
    for t in range(STEPS):
        states.append(sim_state(env))
        actions.append(np.r_[0.8, 0.0, -0.5, 0.0, 0.0, 0.0, -1.0])
        obs.append(lowdim_obs(env.step(actions[-1])[0]))
    path = tmp_path / "tiny.hdf5"
    with h5py.File(path, "w") as f:
        write_demo(
            f.create_group("data"), "demo_0", states=np.stack(states), actions=np.stack(actions),
            rewards=np.zeros(STEPS), dones=np.zeros(STEPS), obs={k: np.stack([o[k] for o in obs[:-1]]) for k in obs[0]},
            next_obs={k: np.stack([o[k] for o in obs[1:]]) for k in obs[0]}, model_xml=xml, pair_id=0,
            role="failure", true_fork=1, failure_mode="miss",
        )  # fmt: skip
    frames = add_images(path, workers=1, size=32, progress=False)
    assert frames == STEPS * 2
    with h5py.File(path, "r") as f:
        demo = f["data/demo_0"]
        for camera in ("agentview", "robot0_eye_in_hand"):
            images = demo["obs"][image_key(camera)][()]
            nxt = demo["next_obs"][image_key(camera)][()]
            assert images.shape == (STEPS, 32, 32, 3) and images.dtype == np.uint8
            assert images.std() > 5  # a scene, not a blank frame
            np.testing.assert_array_equal(nxt[:-1], images[1:])
            assert not np.array_equal(images[0], images[-1])  # the arm moved
        # the first agentview frame is the camera's view of states[0], flipped upright as robomimic stores it
        cam_env = make_can_env(render_cameras=["agentview"], image_size=32)
        cam_env.reset_from_xml_string(cam_env.edit_model_xml(xml))
        reset_to(cam_env, states[0])
        direct = cam_env.sim.render(camera_name="agentview", height=32, width=32)[::-1]
        np.testing.assert_array_equal(demo["obs/agentview_image"][0], direct)
