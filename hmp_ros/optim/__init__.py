"""Motion optimisation: the seed's cost terms, the L-BFGS solver and the experiment cores."""

from .config import ConfigError, OptimizationConfig
from .problem import HumanTask, MotionProblem, RobotTask
from .solver import Evaluation, SolveResult, WarmStart, solve

__all__ = ['ConfigError', 'Evaluation', 'HumanTask', 'MotionProblem', 'OptimizationConfig',
           'RobotTask', 'SolveResult', 'WarmStart', 'solve']
