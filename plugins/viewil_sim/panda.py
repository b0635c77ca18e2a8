"""The Franka Panda in pybullet: what its joints and links are, and the few calls that drive it.

Facts from pybullet_data's ``franka_panda/panda.urdf`` (SIM-NOTES): arm joints 0-6, finger joints 9 and 10 (both
must be commanded; pybullet ignores the URDF mimic), end effector link 11 (``panda_grasptarget``, ~1 cm above the
fingertips), top-down orientation Euler (pi, 0, 0) with the fingers closing along world y.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from viewil_sim.prefix import ArmCommand

__all__ = [
    "ARM_JOINTS",
    "FINGER_JOINTS",
    "EE_LINK",
    "READY_JOINTS",
    "FINGER_OPEN_M",
    "PandaArm",
]

ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS = (9, 10)
EE_LINK = 11
#: "ready" pose: the grasp target near (0.31, 0, 0.485) above the table top
READY_JOINTS = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
FINGER_OPEN_M = 0.04
ARM_MAX_FORCE_N = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)


class PandaArm:
    """Drives one loaded Panda: IK to a top-down hand pose, joint position targets, the fingers, state readouts.

    client: a ``pybullet_utils.bullet_client.BulletClient``; body: the Panda's body id.
    """

    def __init__(
        self,
        client: Any,
        body: int,
        *,
        ik_iterations: int,
        position_gain: float,
        finger_force_n: float,
        finger_speed_mps: float,
    ) -> None:
        self.client = client
        self.body = body
        info = [client.getJointInfo(body, j) for j in ARM_JOINTS]
        self._lower = [float(i[8]) for i in info]
        self._upper = [float(i[9]) for i in info]
        self._ranges = [u - lo for lo, u in zip(self._lower, self._upper, strict=True)]
        self._orn = client.getQuaternionFromEuler([math.pi, 0.0, 0.0])
        self._iterations = ik_iterations
        self._gains = [position_gain] * len(ARM_JOINTS)
        self._finger_force = finger_force_n
        self._finger_speed = finger_speed_mps
        self.closed = False
        self._joints: tuple[float, ...] = READY_JOINTS
        self._opening = FINGER_OPEN_M

    def reset(self) -> None:
        """Teleport to the ready pose at rest, fingers open, with matching motor targets."""
        c = self.client
        for j, q in zip(ARM_JOINTS, READY_JOINTS, strict=True):
            c.resetJointState(self.body, j, q, 0.0)
        for j in FINGER_JOINTS:
            c.resetJointState(self.body, j, FINGER_OPEN_M, 0.0)
        self.command(READY_JOINTS)
        self.set_gripper(closed=False)

    def solve(self, position_m: Any) -> tuple[float, ...]:
        """Arm joint angles (7,) that put the end effector at ``position_m`` (3,) pointing down.

        pybullet's IK starts from the current joint state, so calling it along a path keeps it converged.
        """
        q = self.client.calculateInverseKinematics(
            self.body,
            EE_LINK,
            position_m,
            self._orn,
            lowerLimits=self._lower,
            upperLimits=self._upper,
            jointRanges=self._ranges,
            restPoses=READY_JOINTS,
            maxNumIterations=self._iterations,
        )
        return q[:7]

    def command(self, joints: Any) -> None:
        """Position targets for the seven arm joints."""
        self._joints = tuple(float(q) for q in joints)
        self.client.setJointMotorControlArray(
            self.body,
            ARM_JOINTS,
            self.client.POSITION_CONTROL,
            targetPositions=joints,
            forces=ARM_MAX_FORCE_N,
            positionGains=self._gains,
        )

    def go_toward(self, position_m: Any) -> None:
        """Solve IK for ``position_m`` and command it."""
        self.command(self.solve(position_m))

    def freeze(self) -> None:
        """Hold the joints where they are now (a guarded stop)."""
        states = self.client.getJointStates(self.body, ARM_JOINTS)
        self.command([s[0] for s in states])

    def finger_speed_mps(self) -> float:
        """The faster of the two fingers' joint speeds now, m/s (0 once they rest on an object or their stop)."""
        return max(abs(s[1]) for s in self.client.getJointStates(self.body, FINGER_JOINTS))

    def finger_opening_m(self) -> float:
        """The gap between the two fingers now, metres (0 closed on nothing, 0.08 fully open)."""
        return float(sum(s[0] for s in self.client.getJointStates(self.body, FINGER_JOINTS)))

    def set_gripper(self, *, closed: bool, opening_m: float = FINGER_OPEN_M) -> None:
        """Command both fingers closed (squeezing with the grip force) or open, each ``opening_m`` from the centre
        (fully open by default; a scripted demonstrator pre-shapes the hand to the object's width).
        """
        target = 0.0 if closed else min(opening_m, FINGER_OPEN_M)
        self._opening = opening_m
        for j in FINGER_JOINTS:
            self.client.setJointMotorControl2(
                self.body,
                j,
                self.client.POSITION_CONTROL,
                targetPosition=target,
                force=self._finger_force,
                maxVelocity=self._finger_speed,
            )
        self.closed = closed

    def commands(self) -> ArmCommand:
        """The motor commands in force now (what a restored pybullet state does not hold)."""
        return ArmCommand(joints_rad=self._joints, closed=self.closed, opening_m=self._opening)

    def recommand(self, cmd: ArmCommand) -> None:
        """Issue ``cmd`` again, as it was when it was read (after restoring a saved state)."""
        self.command(cmd.joints_rad)
        self.set_gripper(closed=cmd.closed, opening_m=cmd.opening_m)

    def ee_position(self) -> np.ndarray:
        """(3,) metres, the end effector (grasp target) position."""
        return np.array(self.client.getLinkState(self.body, EE_LINK, computeForwardKinematics=True)[4])

    def finger_forces(self, other: int) -> tuple[float, float]:
        """Total contact normal force, newtons, between each finger and body ``other``."""
        c = self.client
        left = sum(p[9] for p in c.getContactPoints(bodyA=self.body, bodyB=other, linkIndexA=FINGER_JOINTS[0]))
        right = sum(p[9] for p in c.getContactPoints(bodyA=self.body, bodyB=other, linkIndexA=FINGER_JOINTS[1]))
        return float(left), float(right)

    def touching(self, other: int) -> bool:
        """Either finger presses on body ``other`` (a contact point with positive normal force)."""
        c = self.client
        return any(
            p[9] > 0.0 for j in FINGER_JOINTS for p in c.getContactPoints(bodyA=self.body, bodyB=other, linkIndexA=j)
        )

    def contact_force(self, other: int) -> float:
        """Total contact normal force, newtons, between any robot link and body ``other``."""
        return float(sum(p[9] for p in self.client.getContactPoints(bodyA=self.body, bodyB=other)))
