"""What each PETS env shares with its task, written once.

An env module (MuJoCo, numpy) builds, clips and pays with these numbers; its task module (torch,
``pets_torch.tasks``) predicts the same reward from them. This module imports neither MuJoCo nor
torch, so the tasks read it without loading an env class, and ``pets_torch.envs`` registers
every env in :data:`PETS_ENVS` from it.

Constants only one side needs stay with that side: reset noise, frame skip and integrator in the
env modules, the model's input and target transforms in the task modules.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class EnvParams:
    """The interface of one PETS env: its registration, spaces and control cost."""

    env_id: str
    """The gymnasium id it is registered as."""
    entry_point: str
    """``module:Class`` of the env; a string, so that registering loads no MuJoCo."""
    obs_dim: int
    """Observation size (the observations are float64)."""
    act_dim: int
    """Action size, one motor per dimension."""
    action_bound: float
    """Each action dimension lies in ``[-action_bound, action_bound]``: the motors' ctrlrange,
    hence the action space. The env clips to it before simulating and charges the clipped
    action, so the task's reward clamps to it too."""
    action_cost: float
    """``c`` in the reward's control cost ``c * sum(a^2)``."""
    episode_length: int
    """Steps per episode: the registered TimeLimit, and the task's ``episode_length``."""

    @property
    def action_low(self) -> tuple[float, ...]:
        """Lower bound per action dimension."""
        return (-self.action_bound,) * self.act_dim

    @property
    def action_high(self) -> tuple[float, ...]:
        """Upper bound per action dimension."""
        return (self.action_bound,) * self.act_dim


@dataclass(frozen=True, kw_only=True)
class CartpoleSwingUpParams(EnvParams):
    """The cartpole swing-up's interface plus the pole the reward is measured on."""

    pole_length: float
    """Hinge to tip (m): the reward wants the tip at ``(0, pole_length)``, upright above the
    rail's origin, on this length scale. ``assets/cartpole_swingup.xml`` draws its pole and
    ``tip`` site (and the ctrlrange, ``action_bound``) with the same numbers; tests check the
    compiled model against them."""


@dataclass(frozen=True, kw_only=True)
class Reacher3DParams(EnvParams):
    """The reacher3d's interface plus the arm geometry its end effector is computed from.

    The env sets these in the MuJoCo model and the task's torch forward kinematics uses them,
    so the two agree by construction. Every link offset lies along its parent frame's x axis.
    """

    shoulder_pos: tuple[float, float, float]
    """World position of the shoulder-pan joint (axis z)."""
    shoulder_lift_offset: float
    """Pan -> lift joint (axis y), where the upper-arm roll (axis x) also sits (pusher.xml's)."""
    upper_arm_length: float
    """Lift -> elbow flex (axis y), where the forearm roll (axis x) also sits (pusher.xml's)."""
    forearm_length: float
    """Elbow -> wrist flex (axis y), where the wrist roll (axis x) also sits (pusher.xml's)."""
    ee_offset: float
    """Wrist -> the end-effector site ``ee``, along the wrist-roll axis."""


@dataclass(frozen=True, kw_only=True)
class PusherParams(EnvParams):
    """The pusher's interface plus its fixed goal and the weights of its reward's distances."""

    goal_pos: tuple[float, float, float]
    """World position of the goal (pusher.xml's goal body, where the env places it). Its slide
    joints stay at 0 and nothing touches it, so it never moves and is not observed."""
    obj_goal_weight: float
    """Weight of the L1 distance object -> goal."""
    obj_tip_weight: float
    """Weight of the L1 distance object -> arm tip."""


CARTPOLE_SWINGUP = CartpoleSwingUpParams(
    env_id="PETSCartpoleSwingUp-v0",
    entry_point="pets_torch.envs.cartpole_swingup:CartpoleSwingUpEnv",
    obs_dim=4,
    act_dim=1,
    action_bound=3.0,
    action_cost=0.01,
    episode_length=200,
    pole_length=0.6,
)
"""The PETS paper's cartpole swing-up."""

HALFCHEETAH = EnvParams(
    env_id="PETSHalfCheetah-v0",
    entry_point="pets_torch.envs.pets_halfcheetah:PETSHalfCheetahEnv",
    obs_dim=18,
    act_dim=6,
    action_bound=1.0,  # half_cheetah.xml's ctrlrange
    action_cost=0.1,
    episode_length=1000,
)
"""The PETS half-cheetah, its forward velocity observed (first)."""

REACHER3D = Reacher3DParams(
    env_id="PETSReacher3D-v0",
    entry_point="pets_torch.envs.reacher3d:Reacher3DEnv",
    obs_dim=17,
    act_dim=7,
    action_bound=20.0,
    action_cost=0.01,
    episode_length=150,
    shoulder_pos=(0.0, -0.188, 0.0),
    shoulder_lift_offset=0.1,
    upper_arm_length=0.4,
    forearm_length=0.321,
    ee_offset=0.16828,
)
"""The PETS 7-DOF reacher, its 3-D goal in the state."""

PUSHER = PusherParams(
    env_id="PETSPusher-v0",
    entry_point="pets_torch.envs.pets_pusher:PETSPusherEnv",
    obs_dim=20,
    act_dim=7,
    action_bound=2.0,
    action_cost=0.1,
    episode_length=150,
    goal_pos=(0.45, -0.05, -0.323),
    obj_goal_weight=1.25,
    obj_tip_weight=0.5,
)
"""The PETS 7-DOF pusher, its reward paid on the pre-step state."""

PETS_ENVS: tuple[EnvParams, ...] = (CARTPOLE_SWINGUP, HALFCHEETAH, REACHER3D, PUSHER)
"""Every env ``pets_torch.envs`` registers."""
