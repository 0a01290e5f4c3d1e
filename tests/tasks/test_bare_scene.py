"""Engine + sensors together on the real scene: the F/T reading and the tactile estimate."""

import numpy as np

from wamhand_warp.model import robot
from wamhand_warp.model.scene import SceneCfg
from wamhand_warp.devices.sensors import SensorCfg
from wamhand_warp.tasks.case_study.scenario import quat_to_matrix as _quat_to_matrix
from wamhand_warp.tasks.bare_scene import RunCfg, Simulation


def test_tactile_estimate_tracks_true_force_in_a_real_grasp():
    """Integrate the simulated pads of a held object: each finger's estimate is within 0.25 N of the engine."""
    sim = Simulation(RunCfg(duration=1.5))
    result = sim.run()
    rec = result["record"]
    late = rec["time"] > 0.5
    true = rec["true_force"][late, 0, :3]
    est = rec["tactile_force"][late, 0, :3]
    assert true.min() > 2.0  # all three fingertips carry load
    # 40 Hz sample-and-hold of a steady grasp, noise 0.05 N/cm^2 per cell: bias + noise < 0.25 N
    assert np.abs(est - true).max() < 0.25
    assert result["summary"]["worlds"][0]["held"]


def test_ft_sensor_reads_hand_weight_in_sensor_frame():
    """With noise off, the F/T sensor reads the open hand's weight and COM moment to within its resolution."""
    cfg = RunCfg(scene=SceneCfg(grasp=False), sensors=SensorCfg(ft_noise_sigma=(0.0,) * 6), duration=2.0)
    sim = Simulation(cfg)
    sim.run()
    s = sim.engine.signals
    sensor = s.sensor_pose.numpy()[0].astype(np.float64)
    r = _quat_to_matrix(sensor[3:])
    mass, com_w = robot.hand_mass_properties(s.hand_q.numpy()[0].astype(np.float64))
    palm = s.palm_pose.numpy()[0].astype(np.float64)
    com = _quat_to_matrix(palm[3:]) @ com_w + palm[:3]
    f = np.array([0.0, 0.0, -9.81 * mass])
    expected = np.concatenate([r.T @ f, r.T @ np.cross(com - sensor[:3], f)])
    reading = sim.sensors.ft_wrench.numpy()[0]
    assert np.all(np.abs(reading - expected) <= robot.FT_RESOLUTION), (reading, expected)
