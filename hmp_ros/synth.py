"""Procedural motion of the default human: standing, reaching, walking with turns.

A stand-in for demos and for tests that must run without the shared data;
never a substitute for real data in accuracy claims. Deterministic by seed
and smooth (every parameter is blended between key values with a
minimum-jerk profile, and walking is integrated from a smooth speed).
"""

from __future__ import annotations

import math
from typing import Dict, List, Tuple

import numpy as np

from .kinematics import HumanModel
from .skeleton import STATE_DIM, STATE_NAMES

_INDEX = {name: i for i, name in enumerate(STATE_NAMES)}
# Arms hang a little abducted (not at the Euler chain's gimbal lock, |Y| = pi/2).
_ARM_DOWN = 1.3


def _min_jerk(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x ** 3 * (10 - 15 * x + 6 * x ** 2)


def _plan(seconds: float, rng: np.random.Generator) -> List[Tuple[str, float, Dict[str, float]]]:
    """A sequence of (activity, duration, parameters) filling ``seconds``."""
    plan, total = [('stand', 1.5, {})], 1.5
    while total < seconds:
        kind = rng.choice(['reach', 'walk', 'stand'], p=[0.4, 0.45, 0.15])
        if kind == 'reach':
            params = {'side': float(rng.choice([-1.0, 1.0])),
                      'elevation': float(rng.uniform(0.6, 2.2)),
                      'spread': float(rng.uniform(-0.5, 0.6)),
                      'elbow': float(rng.uniform(0.0, 0.8))}
            duration = float(rng.uniform(2.0, 3.0))
        elif kind == 'walk':
            params = {'speed': float(rng.uniform(0.8, 1.3)),
                      'turn': float(rng.uniform(-0.6, 0.6))}
            duration = float(rng.uniform(3.0, 5.0))
        else:
            params, duration = {}, float(rng.uniform(1.0, 2.0))
        plan.append((str(kind), duration, params))
        total += duration
    return plan


def synthesize(seconds: float = 20.0, seed: int = 0, rate: float = 30.0,
               model: HumanModel | None = None) -> np.ndarray:
    """(N, 66) URDF joint values of a procedural motion."""
    if seconds <= 0 or rate <= 0:
        raise ValueError('seconds and rate must be positive')
    model = model or HumanModel.default()
    rng = np.random.default_rng(seed)
    count = int(round(seconds * rate)) + 1
    t = np.arange(count) / rate
    states = np.zeros((count, STATE_DIM))

    def put(name: str, values) -> None:
        states[:, _INDEX[name]] += values

    # Activity envelopes: each rises and falls smoothly inside its segment.
    speed = np.zeros(count)
    yaw_rate = np.zeros(count)
    reach = {'l': np.zeros((count, 3)), 'r': np.zeros((count, 3))}
    start = 0.0
    for kind, duration, params in _plan(seconds, rng):
        local = (t - start) / duration
        inside = (local >= 0) & (local <= 1)
        ramp = np.where(inside, _min_jerk(np.minimum(local, 1 - local) * 4), 0.0)
        if kind == 'walk':
            speed += ramp * params['speed']
            yaw_rate += ramp * params['turn']
        elif kind == 'reach':
            side = 'l' if params['side'] > 0 else 'r'
            reach[side] += ramp[:, None] * np.array(
                [params['elevation'], params['spread'], params['elbow']])
        start += duration

    yaw = np.cumsum(yaw_rate) / rate + float(rng.uniform(-math.pi, math.pi))
    forward = np.stack((np.sin(yaw), -np.cos(yaw)), axis=1)   # the person faces -Y at yaw 0
    xy = np.cumsum(forward * speed[:, None], axis=0) / rate
    phase = 2 * math.pi * np.cumsum(0.9 * speed + 1e-9) / rate  # about one stride per metre
    swing = 0.45 * np.minimum(speed, 1.2)
    put('baseTransX', xy[:, 0])
    put('baseTransY', xy[:, 1])
    put('baseTransZ', model.height() - 0.02 * swing * (1 - np.cos(2 * phase)))
    put('baseRotZ', yaw)
    breathing = 0.02 * np.sin(2 * math.pi * 0.25 * t)
    put('torsoRotX', breathing + 0.05 * swing)
    put('neckRotX', -0.5 * breathing)
    for side, sign in (('l', 1.0), ('r', -1.0)):
        leg = np.sin(phase + (0.0 if side == 'l' else math.pi))
        put(f'{side}HipRotX', -swing * leg)
        # Knee bends in the swing phase; squared so the motion stays smooth.
        bend = 0.5 - 0.5 * np.cos(phase + (0.0 if side == 'l' else math.pi) + math.pi)
        put(f'{side}KneeRotX', 1.2 * swing * bend ** 2)
        put(f'{side}AnkleRotX', 0.3 * swing * leg)
        elevation, spread, elbow = reach[side].T
        arm_swing = 0.6 * swing * leg
        put(f'{side}ShoulderRotX', arm_swing - elevation)
        put(f'{side}ShoulderRotY', sign * (_ARM_DOWN - 0.5 * spread))
        put(f'{side}ElbowRotZ', -sign * (0.25 + 0.4 * swing + elbow * (1 - 0.5 * elevation / 2.2)))
    # The convention of retargeted captures (hmp_ros.retarget): the same joint
    # positions, every bone by its minimal rotation. The Euler chains above give
    # the arms a twist about the bone that no capture has, and the network,
    # trained on captures, would meet it only here.
    from .retarget import state_from_positions
    return state_from_positions(model, model.joint_positions(states))


def synthesize_stamped(seconds: float = 20.0, seed: int = 0, rate: float = 30.0
                       ) -> Tuple[np.ndarray, np.ndarray]:
    """(stamps_ns, states) with stamps starting at 0."""
    states = synthesize(seconds, seed, rate)
    stamps = np.round(np.arange(len(states)) / rate * 1e9).astype(np.int64)
    return stamps, states
