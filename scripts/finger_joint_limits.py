"""How far each finger joint of the JACO model goes past its lower limit when pushed.

    python scripts/finger_joint_limits.py [--torque 0.5] [--iterations 50] [--passes 1]

Loads the arm's URDF in a fresh pybullet (no world, no object), and for each finger
joint in turn drives it towards its lower limit with a velocity motor capped at
``--torque`` for one simulated second, the other joints held at 0; prints each joint's
final angle below its limit (0: the limit held). With 50 solver iterations and
pybullet's default of one pass over the joint constraints in each (``--passes 1``),
``joint_finger_tip_2`` does not hold its limit against 0.2 N m while the other distal
joints hold 5 N m, a solver effect that 200 iterations remove, and so do four passes
(``WorldConfig.joint_solver_passes``, the worlds' default) at a fraction of the cost.
"""

from __future__ import annotations

import argparse

import pybullet as pb

from graspling.sim import jaco_model


def overshoot(torque: float, iterations: int, passes: int = 1) -> dict[str, float]:
    client = pb.connect(pb.DIRECT)
    try:
        pb.setPhysicsEngineParameter(numSolverIterations=iterations,
                                     numNonContactInnerIterations=passes, physicsClientId=client)
        body = pb.loadURDF(str(jaco_model.jaco_urdf_path()), [0, 0, 0], useFixedBase=True,
                           flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)
        joints = range(pb.getNumJoints(body, physicsClientId=client))
        names = {j: pb.getJointInfo(body, j, physicsClientId=client)[1].decode() for j in joints}
        out = {}
        for j in (j for j in joints if names[j].startswith("joint_finger")):
            for k in joints:
                pb.setJointMotorControl2(body, k, pb.POSITION_CONTROL, targetPosition=0.0, force=5.0,
                                         physicsClientId=client)
                pb.resetJointState(body, k, 0.0, physicsClientId=client)
            lower = pb.getJointInfo(body, j, physicsClientId=client)[8]
            pb.setJointMotorControl2(body, j, pb.VELOCITY_CONTROL, targetVelocity=-5.0,
                                     force=torque, physicsClientId=client)
            for _ in range(240):
                pb.stepSimulation(physicsClientId=client)
            out[names[j]] = lower - pb.getJointState(body, j, physicsClientId=client)[0]
        return out
    finally:
        pb.disconnect(client)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--torque", type=float, default=0.5, help="N m pushing each joint")
    parser.add_argument("--iterations", type=int, default=50, help="pybullet solver iterations")
    parser.add_argument("--passes", type=int, default=1,
                        help="passes over the joint constraints in each solver iteration")
    args = parser.parse_args()
    for name, past in overshoot(args.torque, args.iterations, args.passes).items():
        print(f"{name:22s} {max(past, 0.0):6.3f} rad past its lower limit")


if __name__ == "__main__":
    main()
