"""Robot models from URDF (Pinocchio) with a torch autograd bridge."""

from .model import CollisionBody, RobotModel

__all__ = ['CollisionBody', 'RobotModel']
