"""The online core under bad input: the speed limits, recovery, and fuzzing.

Frames go through the path of ``predictor_node`` (frame check, the JointState
adapter, :meth:`OnlinePredictor.add`), built as real ``sensor_msgs``
messages from a shipped walk. The network is a tiny real one made from that
walk's statistics (the shipped model is not needed). The properties: no
exception escapes; every prediction is finite and within the documented
limits; and a valid stream gives exactly the output of a fresh core fed only
that stream, whatever malformed frames were mixed into it.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import List, Optional

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir
from sensor_msgs.msg import JointState

from hmp_ros import limits
from hmp_ros import state as state_layout
from hmp_ros.bag_io import read_human_bag
from hmp_ros.kinematics import HumanModel
from hmp_ros.model.predictor import MotionPredictor
from hmp_ros.online import CONFIRM_FRAMES, OnlinePredictor
from hmp_ros.rotations import euler_xyz_to_matrix
from hmp_ros.skeleton import NUM_ROTATIONS, STATE_DIM, STATE_NAMES
from hmp_ros.synth import synthesize
from msg_adapters.joint_state import array_to_joint_state, joint_state_to_array
from msg_adapters.robot import check_frame
from shared_data import REPO_ROOT
from tiny_checkpoint import save_tiny_checkpoint, strided_windows

# Hypothesis keeps caches under its home directory: not in the checkout.
set_hypothesis_home_dir(Path(tempfile.gettempdir()) / 'hmp_ros-hypothesis')

BAGS = sorted((REPO_ROOT / 'bags').glob('*.mcap'))
CLIP = REPO_ROOT / 'bags' / 'dataset-2_walk_normal_006.mcap'
# The clip's stamps start at 0; moved to a wall-clock time so that a zero
# stamp is what it is on a live robot: unstamped.
T0 = 1_700_000_000 * 10**9
HORIZON = 8
N_VALID = 40            # valid frames per fuzzed stream: ready after 30
MAX_GAP_NS = 500_000_000  # OnlinePredictor's default max_gap
NAMES = list(STATE_NAMES)


def fuzz(examples: int):
    return settings(max_examples=examples, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@pytest.fixture(scope='module')
def clip():
    recording = read_human_bag(CLIP)
    return T0 + recording.stamps_ns, recording.states, HumanModel.from_urdf_string(recording.urdf)


@pytest.fixture(scope='module')
def network(clip, tmp_path_factory):
    windows = strided_windows(state_layout.urdf_to_expmap(clip[1], time_axis=0), 15)
    path = save_tiny_checkpoint(tmp_path_factory.mktemp('model') / 'tiny.safetensors', windows,
                                seed=0, rate=30.0)
    return MotionPredictor.from_checkpoint(path)


def message(stamp_ns: int, state, names=NAMES, frame_id: str = 'world') -> JointState:
    msg = array_to_joint_state(JointState, 0, np.zeros(len(names)), names=names,
                               frame_id=frame_id)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 10**9)
    msg.position = [float(v) for v in state]
    return msg


def feed(online: OnlinePredictor, msg) -> Optional[bool]:
    """predictor_node's path for a JointState: the frame, the adapter, the core.

    None when refused before the core; the core itself must not raise: the
    adapter lets through only what it accepts."""
    try:
        check_frame(msg.header.frame_id, 'world', 'JointState')
        stamp, positions = joint_state_to_array(msg)
    except ValueError:
        return None
    return online.add(stamp, positions)


def assert_publishable(prediction) -> None:
    """Finite, within the documented limits, and accepted by our own adapter."""
    states = prediction.states_urdf
    assert np.isfinite(states).all() and np.isfinite(prediction.key_points).all()
    assert (np.abs(states[:, :3]) <= limits.MAX_BASE_POSITION).all()
    assert (np.abs(states[:, 3:]) <= limits.MAX_JOINT_ANGLE).all()
    assert (np.abs(prediction.key_points) <= limits.MAX_BASE_POSITION).all()
    assert (np.diff(prediction.stamps_ns) > 0).all()
    for stamp, state in zip(prediction.stamps_ns, states):
        joint_state_to_array(array_to_joint_state(JointState, int(stamp), state))


def snapshot(online: OnlinePredictor):
    """What the node can observe of the history (and predicts from)."""
    out = (online.ready(), online.last_stamp(), online.stats()['buffered'],
           online.pending_stamps(None, most=10**6))
    if online.ready():
        grid, history = online.history()
        out += (grid.tolist(), history.tobytes())
    return out


# ----------------------------------------------------------- deterministic
@pytest.mark.parametrize('bag', BAGS, ids=[b.stem for b in BAGS])
def test_real_motion_is_never_too_fast(network, bag):
    """Every frame of every shipped bag is accepted through the node's path."""
    recording = read_human_bag(bag)
    online = OnlinePredictor(network)
    for stamp, state in zip(T0 + recording.stamps_ns, recording.states):
        assert feed(online, message(stamp, state)), online.last_drop()
    stats = online.stats()
    assert stats['too_fast'] == stats['resets'] == 0
    assert stats['accepted'] == stats['received'] == len(recording.states)


@pytest.mark.parametrize('rate', [30.0, 120.0])
def test_synthetic_motion_is_never_too_fast(network, rate):
    motion = synthesize(6.0, seed=4, rate=rate)
    online = OnlinePredictor(network)
    for i, state in enumerate(motion):
        assert online.add(T0 + round(i * 1e9 / rate), state), online.last_drop()
    assert online.stats()['too_fast'] == 0


def test_rotation_steps_are_the_angle_between_the_rotations():
    rng = np.random.default_rng(5)
    a, b = rng.uniform(-2 * math.pi, 2 * math.pi, (2, STATE_DIM))
    ra = euler_xyz_to_matrix(a[3:].reshape(NUM_ROTATIONS, 3))
    rb = euler_xyz_to_matrix(b[3:].reshape(NUM_ROTATIONS, 3))
    cos = (np.einsum('rji,rjk->rik', ra, rb).trace(axis1=1, axis2=2) - 1) / 2
    np.testing.assert_allclose(limits.rotation_steps(a, b), np.arccos(np.clip(cos, -1, 1)),
                               atol=1e-7)
    # Angles wrapped by a full turn are no motion at all (pi to -pi on a tracker).
    wrapped = a.copy()
    wrapped[3:] -= 2 * math.pi * np.sign(a[3:])
    assert limits.rotation_steps(a, wrapped).max() < 1e-6
    assert limits.implausible_motion(1_000_000, a, wrapped) is None


def _filled(network, clip, n=35, start=0):
    stamps, states, human = clip
    online = OnlinePredictor(network, human=human, horizon=HORIZON)
    for i in range(start, start + n):
        assert online.add(int(stamps[i]), states[i])
    return online


def test_a_too_fast_state_is_dropped_and_explained(network, clip):
    stamps, states, _ = clip
    online = _filled(network, clip)
    before = snapshot(online)
    moved = states[35].copy()
    moved[1] += 2.0                                       # 2 m in one frame: 60 m/s
    assert not online.add(int(stamps[35]), moved)
    assert 'base moved 2' in online.last_drop() and '10 m/s' in online.last_drop()
    turned = states[35].copy()
    turned[NAMES.index('lElbowRotX')] += math.pi          # lElbow flipped in 33 ms
    assert not online.add(int(stamps[35]), turned)
    assert 'lElbow' in online.last_drop()
    assert online.stats()['too_fast'] == 2 and snapshot(online) == before
    assert online.add(int(stamps[35]), states[35])          # the real frame goes on
    assert online.stats()['resets'] == 0


def test_a_person_who_really_moved_is_followed_after_three_states(network, clip):
    """A tracker that re-identified someone 3 m away: not refused forever."""
    stamps, states, human = clip
    online = _filled(network, clip)
    shifted = states.copy()
    shifted[:, 0] += 3.0
    results = [online.add(int(stamps[i]), shifted[i]) for i in range(35, 35 + CONFIRM_FRAMES)]
    assert results == [False] * (CONFIRM_FRAMES - 1) + [True]
    stats = online.stats()
    assert stats['too_fast'] == CONFIRM_FRAMES and stats['resets'] == 1
    assert stats['buffered'] == CONFIRM_FRAMES
    fresh = OnlinePredictor(network, human=human, horizon=HORIZON)
    for i in range(35, 80):
        if i >= 35 + CONFIRM_FRAMES:
            assert online.add(int(stamps[i]), shifted[i])
        fresh.add(int(stamps[i]), shifted[i])
    assert snapshot(online) == snapshot(fresh)


def test_an_absurd_first_state_does_not_block_the_stream(network, clip):
    """The first state has nothing to be checked against: if it was the
    absurd one, the real stream takes over after three states."""
    stamps, states, human = clip
    online = OnlinePredictor(network, human=human, horizon=HORIZON)
    absurd = states[0].copy()
    absurd[:3] = [400.0, -300.0, 2.0]
    assert online.add(int(stamps[0]) - 1_000_000, absurd)
    fresh = _filled(network, clip, n=40)
    for i in range(40):
        online.add(int(stamps[i]), states[i])
    assert snapshot(online) == snapshot(fresh)
    np.testing.assert_array_equal(online.step().states_urdf, fresh.step().states_urdf)


@pytest.mark.parametrize('stamp', [0, T0 - 10 * 10**9, T0 + 10**6 * 10**9, -(2**31) * 10**9],
                         ids=['zero', '10 s back', '1e6 s ahead', 'int32 min'])
def test_one_frame_far_in_time_is_undone_when_the_stream_goes_on(network, clip, stamp):
    stamps, states, _ = clip
    online, clean = _filled(network, clip), _filled(network, clip)
    assert online.add(stamp, states[100])
    assert online.stats()['resets'] == 1 and not online.ready()   # as any gap
    for i in range(35, 40):
        assert online.add(int(stamps[i]), states[i])
        clean.add(int(stamps[i]), states[i])
    assert online.stats()['resets_undone'] == 1
    assert 'stream went on' in online.last_drop()
    assert snapshot(online) == snapshot(clean)
    np.testing.assert_array_equal(online.step().states_urdf, clean.step().states_urdf)


def test_a_real_restart_is_kept(network, clip):
    """A recording played again from its start (10 s back): a new history,
    not undone, once it has three states."""
    stamps, states, human = clip
    online = _filled(network, clip, n=35, start=60)
    replay = stamps - stamps[60] + stamps[0]   # the same clip, 2 s earlier on the clock
    fresh = OnlinePredictor(network, human=human, horizon=HORIZON)
    for i in range(40):
        assert online.add(int(replay[i]), states[i])
        fresh.add(int(replay[i]), states[i])
    assert online.stats()['resets'] == 1 and online.stats()['resets_undone'] == 0
    # The old stream's next frame is now a jump of its own.
    assert online.add(int(stamps[95]), states[95]) and online.stats()['resets'] == 2
    assert online.add(int(replay[40]), states[40]) and online.stats()['resets_undone'] == 1
    fresh.add(int(replay[40]), states[40])
    assert snapshot(online) == snapshot(fresh)


def test_the_core_refuses_values_beyond_the_limits(network, clip):
    online = OnlinePredictor(network)
    state = clip[1][0].copy()
    state[10] = 1e30
    with pytest.raises(ValueError, match=f'physical limits .* {NAMES[10]} = 1e\\+30'):
        online.add(T0, state)
    with pytest.raises(ValueError, match='ROS time'):
        online.add(2**31 * 10**9, clip[1][0])
    with pytest.raises(ValueError, match='max_base_speed'):
        OnlinePredictor(network, max_base_speed=0.0)
    with pytest.raises(ValueError, match='max_joint_speed'):
        OnlinePredictor(network, max_joint_speed=math.inf)
    assert online.stats()['received'] == 0


# -------------------------------------------------------------- fuzzing
ADAPTER_FAULTS = ['nan', 'inf', 'huge', 'just_beyond', 'short', 'long', 'empty', 'duplicate',
                  'unknown', 'frame']
STREAM_FAULTS = ['repeat', 'back', 'zero', 'future', 'past', 'fast_base', 'fast_joint']
FAULT = st.tuples(st.sampled_from(ADAPTER_FAULTS + STREAM_FAULTS),
                  st.integers(0, 2**62), st.integers(0, 2**32 - 1))
STARTS = list(range(0, 190, 30))


class Garbage:
    """Builds the malformed messages of one example.

    Frames the core may buffer (stream faults) are made unlike each other --
    each base offset 10 m from the others, each flipped joint a different one,
    each far stamp at least 1 s from the others -- so that no three of them
    form a plausible stream of their own, which the core must follow (it
    cannot tell such a stream from a real one)."""

    def __init__(self, stamps, states, seed):
        self.stamps, self.states = stamps, states
        self.rng = np.random.default_rng(seed)
        self.joints = list(self.rng.permutation(NUM_ROTATIONS))
        self.offsets = 0
        self.far = 0

    def build(self, kind: str, gap: int, start: int, magnitude: int, seed: int) -> JointState:
        rng = np.random.default_rng(seed)
        last = self.stamps[start + max(gap - 1, 0)]          # the valid frame before the gap
        nxt = self.stamps[start + gap]
        state = self.states[start + max(gap - 1, 0)].copy()
        names = NAMES
        if kind in ADAPTER_FAULTS:
            stamp = last + 1
            index = magnitude % STATE_DIM
            if kind in ('nan', 'inf', 'huge'):
                state[index] = {'nan': math.nan, 'inf': -math.inf, 'huge': 1e30}[kind]
            elif kind == 'just_beyond':
                bound = limits.MAX_BASE_POSITION if index < 3 else limits.MAX_JOINT_ANGLE
                state[index] = math.copysign(math.nextafter(bound, math.inf), rng.normal())
            elif kind == 'short':
                state = state[:index]
                names = NAMES[:index]
            elif kind == 'long':
                return message(stamp, list(state) + [0.0], NAMES + ['extraRotX'])
            elif kind == 'empty':
                state, names = [], []
            elif kind == 'duplicate':
                names = list(NAMES)
                names[index] = names[(index + 1 + seed % (STATE_DIM - 1)) % STATE_DIM]
            elif kind == 'unknown':
                names = list(NAMES)
                names[index] = 'tailRotX'
            elif kind == 'frame':
                return message(stamp, state, frame_id='map')
            return message(stamp, state, names)
        if kind in ('fast_base', 'fast_joint'):
            # Stamped between the valid frames: only the speed gives it away.
            if gap == 0:
                # A flipped joint is only caught within 60 ms (50 rad/s): the
                # absurd first state must be one the core can tell apart.
                stamp = nxt - 1 - magnitude % (30_000_000 if kind == 'fast_joint' else MAX_GAP_NS - 2)
            else:
                stamp = last + 1 + magnitude % (nxt - last - 1)
            if kind == 'fast_joint' and self.joints:
                j = 3 + 3 * self.joints.pop()
                state[j] += math.pi if state[j] <= 0 else -math.pi   # half a turn, within 2 pi
            else:
                self.offsets += 1
                direction = rng.normal(size=3)
                state[:3] += 10.0 * self.offsets * direction / np.linalg.norm(direction)
        else:
            # A real pose of the clip, names shuffled, with a bad stamp.
            state = self.states[rng.integers(len(self.states))].copy()
            perm = rng.permutation(STATE_DIM)
            names, state = [NAMES[i] for i in perm], state[perm]
            self.far += 1
            far = self.far * 10**9 + magnitude % (4 * 10**17)      # >= 1 s, up to 4e8 s
            stamp = {'repeat': last,
                     'back': last - 1 - magnitude % (20 * 10**9)
                     - (MAX_GAP_NS if gap == 0 else 0),
                     'zero': 0, 'future': nxt + far, 'past': last - far}[kind]
        return message(stamp, state, names)


def _sanitised(gaps: List[list]) -> List[list]:
    """The rules under which the property holds (see Garbage): at most
    CONFIRM_FRAMES - 1 frames the core may buffer between two valid frames;
    before the first valid frame no 'repeat' (the first valid frame would be
    the duplicate) and 'back' is beyond max_gap (a state just before the
    stream starts is a valid one); and an absurd first state (a 'fast' fault
    before the first valid frame, which nothing can be checked against) must
    not be followed by more buffered garbage until the stream is confirmed."""
    out = []
    for gap, faults in enumerate(gaps):
        kept, buffered = [], 0
        for kind, magnitude, seed in faults:
            if kind in STREAM_FAULTS:
                if buffered == CONFIRM_FRAMES - 1 or (gap == 0 and kind == 'repeat'):
                    continue
                if 0 < gap < CONFIRM_FRAMES and any(k.startswith('fast') for k, _, _ in out[0]):
                    continue
                buffered += 1
            kept.append((kind, magnitude, seed))
        out.append(kept)
    return out


_FRESH = {}


def _fresh_run(network, clip, start: int):
    """Snapshots and predictions of a core fed only the valid frames (cached)."""
    if start not in _FRESH:
        stamps, states, human = clip
        online = OnlinePredictor(network, human=human, horizon=HORIZON)
        snaps, predictions = [], []
        for i in range(N_VALID):
            feed(online, message(stamps[start + i], states[start + i]))
            snaps.append(snapshot(online))
            predictions.append(online.step() if online.ready() else None)
        _FRESH[start] = snaps, predictions
    return _FRESH[start]


@settings(parent=fuzz(int(os.environ.get('HMP_FUZZ_ONLINE', 200))))
@given(start=st.sampled_from(STARTS), seed=st.integers(0, 2**32 - 1),
       gaps=st.lists(st.lists(FAULT, max_size=4), min_size=N_VALID, max_size=N_VALID),
       shuffle_valid=st.booleans(), check_at=st.integers(30, N_VALID - 1))
def test_malformed_frames_do_not_change_the_output(network, clip, start, seed, gaps,
                                                   shuffle_valid, check_at):
    stamps, states, human = clip
    fresh_snaps, fresh_predictions = _fresh_run(network, clip, start)
    online = OnlinePredictor(network, human=human, horizon=HORIZON)
    garbage = Garbage(stamps, states, seed)
    rng = np.random.default_rng(seed)
    for i, faults in enumerate(_sanitised(gaps)):
        for kind, magnitude, fault_seed in faults:
            result = feed(online, garbage.build(kind, i, start, magnitude, fault_seed))
            if kind in ADAPTER_FAULTS:
                assert result is None, f'{kind} got through the adapter'
        state, names = states[start + i], NAMES
        if shuffle_valid:   # the same frame with its joints listed in another order
            perm = rng.permutation(STATE_DIM)
            state, names = state[perm], [NAMES[k] for k in perm]
        feed(online, message(stamps[start + i], state, names))
        if i >= CONFIRM_FRAMES - 1:
            assert snapshot(online) == fresh_snaps[i], (i, online.stats(), online.last_drop())
        if i in (check_at, N_VALID - 1):
            prediction = online.step()
            assert_publishable(prediction)
            want = fresh_predictions[i]
            np.testing.assert_array_equal(prediction.stamps_ns, want.stamps_ns)
            np.testing.assert_array_equal(prediction.states_urdf, want.states_urdf)
            np.testing.assert_array_equal(prediction.key_points, want.key_points)


ANY_STAMP = st.one_of(st.integers(), st.integers(-(2**63), 2**63), st.floats(), st.booleans(),
                      st.just(None), st.text(max_size=3))
VALUE = st.one_of(st.floats(), st.sampled_from([math.nan, math.inf, 1e30, -1e30, 1e3, 7.0]),
                  st.floats(-4, 4))


@pytest.fixture(scope='module')
def core(network):
    return OnlinePredictor(network)


@settings(parent=fuzz(3000))
@given(stamp=ANY_STAMP, frame=st.integers(0, 229) | st.none(), short=st.lists(VALUE, max_size=8),
       edits=st.lists(st.tuples(st.integers(0, STATE_DIM - 1), VALUE), max_size=3),
       person=st.sampled_from(['default', 'bob', '']))
def test_add_raises_only_value_error(core, clip, stamp, frame, short, edits, person):
    """Straight into the core, anything at all: a bool or a ValueError."""
    if frame is None:
        state = short                     # the wrong size
    else:                                 # a real state with a few values changed
        state = clip[1][frame].copy()
        for index, value in edits:
            state[index] = value
    online = core
    online.reset()
    try:
        accepted = online.add(stamp, state, person=person)
    except ValueError:
        assert online.stats()['accepted'] == 0
        return
    assert accepted is True and online.last_stamp(person) == int(stamp)
    assert np.isfinite(state).all() and (np.abs(state) <= limits.STATE_BOUNDS).all()


@settings(parent=fuzz(200))
@given(steps=st.lists(st.tuples(st.integers(-2 * 10**9, 2 * 10**9) | st.integers(1, 5 * 10**7),
                                st.integers(0, 229), st.floats(-1.0, 1.0),
                                st.integers(0, STATE_DIM - 1),
                                st.floats(-limits.MAX_JOINT_ANGLE, limits.MAX_JOINT_ANGLE)),
                      min_size=30, max_size=80))
def test_any_plausible_looking_stream_gives_bounded_predictions(network, clip, steps):
    """Stamps jumping about, real poses of the clip picked at random, shifted
    and with one value anywhere within the limits: never an exception, a
    history in time order, and predictions fit to publish."""
    stamps, states, human = clip
    online = OnlinePredictor(network, human=human, horizon=HORIZON)
    stamp = T0
    for dt, frame, shift, index, value in steps:
        stamp += dt
        state = states[frame].copy()
        state[:3] += shift
        if index >= 3:
            state[index] = value
        online.add(stamp, state)
        buffered = online.pending_stamps(None, most=10**6)
        assert buffered == sorted(set(buffered))
    if online.ready():
        assert_publishable(online.step())
