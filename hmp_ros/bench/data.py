"""The clips the benchmark streams: reaching clips with their wrist goals, walking clips.

A :class:`Clip` is one recorded person as an online node would receive it:
URDF states at the model rate with integer-nanosecond stamps, the subject's
kinematics, and (for goal cycles) the key point that gets the goal and its
true position in every frame.

* :func:`reaching_clips`: the reaching windows of the test split
  (:func:`hmp_ros.evaluation.experiments.reaching_windows`: raise-up-*
  clips whose observed second ends at the raise onset). Each clip is
  streamed from the first frame of its window's padded sequence, so that
  the window's own cycle is one of the streamed cycles; before the clip the
  person stands still (the first frame held), as in the experiment.
* :func:`walking_clips`: the test-split walk clips of the data.
* :func:`shipped_clips`: the walking bags shipped in ``bags/`` (real
  test-split clips), the fallback when the shared data is absent.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

from ..kinematics import HumanModel
from ..skeleton import KEY_POINT_INDEX

REACHING_CONTENTS = ('raise-up-right-hand', 'raise-up-left-hand', 'raise-up-both-hands')
WALK_CONTENT = 'walk'


@dataclass
class Clip:
    name: str
    stamps_ns: np.ndarray        # (N,) int64, at the model rate
    states: np.ndarray           # (N, 66) URDF joint values
    human: HumanModel
    goal_key_point: str = 'rWrist'
    pad: int = 0                 # leading frames that hold the clip's first frame
    first_cycle: int = 0         # earliest frame a goal cycle runs on

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def goal_points(self) -> np.ndarray:
        """(N, 3): the true position of the goal key point in every frame."""
        return self.human.key_points(self.states)[:, KEY_POINT_INDEX[self.goal_key_point]]


def stamps(count: int, rate: float) -> np.ndarray:
    return np.round(np.arange(count) * 1e9 / rate).astype(np.int64)


def spread(items: Sequence, most: Optional[int]) -> list:
    """At most ``most`` items evenly spread over the list (all of them if fewer)."""
    items = list(items)
    if most is None or len(items) <= most:
        return items
    keep = np.unique(np.linspace(0, len(items) - 1, most).round().astype(int))
    return [items[i] for i in keep]


def _archives(data: Path, contents: Sequence[str]) -> List[Path]:
    found = [data / f'{content}.tar.xz' for content in contents]
    return [p for p in found if p.exists()]


def reaching_clips(data: Path, most: Optional[int], rate: float) -> List[Clip]:
    """The reaching windows of the test split as streamed clips (see the module doc)."""
    from ..dataset import load_motions, pad_start
    from ..evaluation.experiments import ONSET_RISE, OBSERVED, reaching_windows

    archives = _archives(data, REACHING_CONTENTS)
    if not archives:
        raise FileNotFoundError(f'{data}: no raise-up-*.tar.xz archives')
    motions = load_motions(archives, split='test', progress=False, rate=rate)
    windows = spread(reaching_windows(motions), most)
    clips = []
    for window in windows:
        motion = window.motion
        index = KEY_POINT_INDEX[window.wrist]
        height = motion.model.key_points(motion.states)[:, index, 2]
        onset = int(np.flatnonzero(height > height[0] + ONSET_RISE)[0])
        pad = max(0, OBSERVED - 1 - onset)
        states = pad_start(motion.states, len(motion.states) + pad)
        # The window's observed second is frames start .. start + 29 of this sequence.
        expmap = pad_start(motion.expmap, len(motion.expmap) + pad)
        if not np.allclose(expmap[window.start:window.start + OBSERVED], window.observed):
            raise RuntimeError(f'{motion.name}: padded clip does not contain its reaching window')
        # Goal cycles start at the window's own cycle: its observed second ends at the onset.
        clips.append(Clip(motion.name, stamps(len(states), rate), states, motion.model,
                          window.wrist, pad, window.start + OBSERVED - 1))
    return clips


def walking_clips(data: Path, most: Optional[int], rate: float) -> List[Clip]:
    """Test-split walk clips of the shared data."""
    from ..dataset import load_motions

    archives = _archives(data, (WALK_CONTENT,))
    if not archives:
        raise FileNotFoundError(f'{data}: no {WALK_CONTENT}.tar.xz archive')
    motions = spread(load_motions(archives, split='test', progress=False, rate=rate), most)
    return [Clip(m.name, stamps(len(m.states), rate), m.states, m.model) for m in motions]


def shipped_clips(most: Optional[int] = None) -> List[Clip]:
    """The shipped walking bags (their recorded stamps; goal key point rWrist)."""
    from ..bag_io import read_human_bag
    from ..sample_bags import shipped_walking_bags

    clips = []
    for path in spread(shipped_walking_bags(), most):
        recording = read_human_bag(path)
        human = HumanModel.from_urdf_string(recording.urdf) if recording.urdf \
            else HumanModel.default()
        clips.append(Clip(path.stem, np.asarray(recording.stamps_ns, dtype=np.int64),
                          np.asarray(recording.states, dtype=np.float64), human))
    return clips
