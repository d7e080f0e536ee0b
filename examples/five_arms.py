"""Five arms of five models (one a hand-written URDF loaded by path) carry a bar: face grasps, IK, MIC."""

import numpy as np
import pinocchio as pin

from mic_pin.core.grasp import face_grasp
from mic_pin.core.payload import Payload
from mic_pin.core.robots import load_robot, project_urdf_dir
from mic_pin.core.trajectory import PointToPoint
from mic_pin.scenarios import CooperativeTask, run_task
from mic_pin.sim import Scene, solve_grasp_configuration
from mic_pin.viz import replay_from_result

bar = Payload.bar(2.0, length=1.0, width=0.08, name="bar")  # 1 m along x, 8 cm square section
my_arm = project_urdf_dir() / "arm6.urdf"  # any URDF path works: name its TCP frame
# (robot, base x, base y [m], base yaw [rad], face of the bar, grasp offset along the bar [m])
layout = [
    ("panda", -0.3, -0.55, np.pi / 2, "-y", -0.3),
    ("ur5", 0.3, -0.55, np.pi / 2, "-y", 0.3),
    ("xarm7", -0.3, 0.55, -np.pi / 2, "+y", -0.3),
    ("ur10", 0.3, 0.75, -np.pi / 2, "+y", 0.3),
    (my_arm, 1.1, 0.0, np.pi, "+x", 0.0),
]
robots, grasps = [], []
for i, (robot, x, y, yaw, face, u) in enumerate(layout):
    base = pin.SE3(pin.utils.rotate("z", yaw), np.array([x, y, 0.0]))
    ee = "tool0" if robot == my_arm else None
    robots.append(load_robot(robot, base=base, prefix=f"arm{i}_", ee_frame=ee, with_geometry=False))
    grasps.append(face_grasp(i, bar, face, approach_axis=robots[i], offset=(u, 0.0) if face != "+x" else (0.0, 0.0)))
scene = Scene(arms=robots, payload=bar, grasps=grasps, name="five_arms")
start = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.45]))
state = solve_grasp_configuration(scene, start)  # from each robot's default pose: no guesses, no tuning
goal = pin.SE3(pin.utils.rotate("z", 0.1), np.array([0.05, 0.0, 0.5]))  # up 5 cm, forward 5 cm, yaw 0.1 rad
task = CooperativeTask("five arms", scene, state, PointToPoint(start, goal, 0.8), duration=1.0)

if __name__ == "__main__":  # run it with MIC and write a Meshcat replay (open five_arms.html in a browser)
    run, m = (r := run_task(task, "mic")), r.metrics
    print(f"completed {m.completed}; object error rms {m.object_error_rms:.3g} m, final {m.object_error_final:.3g} m")
    print("replay:", replay_from_result(run.result, robots, bar, "five_arms.html"))
