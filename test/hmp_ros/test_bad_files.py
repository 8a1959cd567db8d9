"""Bad files and missing parts (issue 9), at the level of the commands and nodes.

Every bad input is a real file: bags written by the project's own writer and
then truncated or overwritten, bags written with rosbags directly, real
checkpoints edited on disk, YAML files. Each must give one error line naming
the file, exit code 1, and leave nothing behind.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hmp_ros.bag_io import (
    DEFAULT_HUMAN_MODEL,
    JOINT_STATES_TOPIC,
    HumanBagError,
    read_human_bag,
    write_human_bag,
)
from hmp_ros.cli import main as hmp
from hmp_ros.kinematics import HumanModel
from hmp_ros.optim.config import ConfigError, OptimizationConfig
from hmp_ros.scene import SceneError, load_scene
from hmp_ros.synth import synthesize_stamped
from hmp_ros_nodes import bag_player
from hmp_ros_nodes.bag_player import BagPlayer, BagPlayerError

REPO_ROOT = Path(__file__).resolve().parents[2]
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
SECONDS = 3.0   # 91 frames: enough for forecast windows (60 frames), small files


@pytest.fixture
def context():
    """A private rclpy context per test, so nodes of one test never see another's."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


def _env():
    env = dict(os.environ)  # carries the conftest's local-only ROS settings
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO_ROOT), env.get('PYTHONPATH')]))
    return env


@pytest.fixture(scope='module')
def good(tmp_path_factory):
    """Valid bags of a synthetic walk, one per layout, with and without a description."""
    root = tmp_path_factory.mktemp('good')
    stamps, states = synthesize_stamped(SECONDS, seed=5)
    urdf = HumanModel.default().to_urdf()
    bags = {name: write_human_bag(root / name, stamps, states, urdf, storage)
            for name, storage in [('walk.mcap', None), ('walk.db3', None),
                                  ('walk_dir', 'mcap')]}
    bags['bare'] = write_human_bag(root / 'bare.mcap', stamps, states, None)
    return bags


def _copy(src: Path, dst: Path) -> Path:
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copyfile(src, dst)
    return dst


def _rosbags_bag(path: Path, messages) -> Path:
    """A bag written with rosbags directly: ``messages`` = [(topic, type, time, msg)]."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for topic, msgtype, t, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
            writer.write(conns[topic], t, TYPESTORE.serialize_cdr(msg, msgtype))
    return path


# -- the bad bags -----------------------------------------------------------------

def _truncated(good, d):
    raw = good['walk.mcap'].read_bytes()
    (d / 'cut.mcap').write_bytes(raw[:len(raw) // 2])
    return d / 'cut.mcap', 'not a readable ROS 2 bag'


def _truncated_db3(good, d):
    raw = good['walk.db3'].read_bytes()
    (d / 'cut.db3').write_bytes(raw[:len(raw) // 2])
    return d / 'cut.db3', 'not a readable ROS 2 bag'


def _overwritten(good, d):
    # Bytes in the middle of the data section, as a bad disk sector would.
    raw = bytearray(good['walk.mcap'].read_bytes())
    middle = len(raw) // 2
    raw[middle:middle + 256] = b'\xff' * 256
    (d / 'garbled.mcap').write_bytes(bytes(raw))
    return d / 'garbled.mcap', 'corrupt or truncated bag'


def _overwritten_db3(good, d):
    raw = bytearray(good['walk.db3'].read_bytes())
    middle = len(raw) // 2
    raw[middle:middle + 256] = b'\xff' * 256
    (d / 'garbled.db3').write_bytes(bytes(raw))
    return d / 'garbled.db3', 'non-finite positions'   # 0xff bytes read as NaN


def _zero_bytes(good, d):
    (d / 'zero.mcap').write_bytes(b'')
    return d / 'zero.mcap', 'empty'


def _not_a_bag(good, d):
    (d / 'notes.db3').write_text('these are not the messages you are looking for\n')
    return d / 'notes.db3', 'not a database'


def _no_topics(good, d):
    return _rosbags_bag(d / 'nothing', []), 'empty bag'


def _no_messages(good, d):
    with Writer(d / 'silent', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.add_connection(JOINT_STATES_TOPIC, 'sensor_msgs/msg/JointState',
                              typestore=TYPESTORE)
    return d / 'silent', 'has no messages'


def _string_topic(good, d):
    string = TYPESTORE.types['std_msgs/msg/String']
    path = _rosbags_bag(d / 'strings', [(JOINT_STATES_TOPIC, 'std_msgs/msg/String', 1,
                                         string(data='baseTransX: 0.1'))])
    return path, 'has type std_msgs/msg/String, expected sensor_msgs/msg/JointState'


def _repeated_stamps(good, d):
    from msg_adapters.joint_state import array_to_joint_state

    js = TYPESTORE.types['sensor_msgs/msg/JointState']
    _, states = synthesize_stamped(0.2, seed=0)
    stamps = [10, 20, 20, 30, 40, 50][:len(states)]
    path = _rosbags_bag(d / 'twice', [(JOINT_STATES_TOPIC, 'sensor_msgs/msg/JointState', t,
                                       array_to_joint_state(js, t, row))
                                      for t, row in zip(stamps, states)])
    return path, 'repeat an earlier header stamp (first: 20 ns)'


def _garbled_metadata(good, d):
    bag = _copy(good['walk_dir'], d / 'meta')
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: [9\n')
    return bag, 'not a readable ROS 2 bag'


def _metadata_miscounts(good, d):
    # The index promises more states than the storage holds: messages were lost.
    bag = _copy(good['walk_dir'], d / 'lost')
    meta = bag / 'metadata.yaml'
    n = len(read_human_bag(good['walk_dir']))
    text = meta.read_text()
    assert f'message_count: {n}\n' in text
    meta.write_text(text.replace(f'message_count: {n}\n', f'message_count: {n + 40}\n'))
    return bag, f'index lists {n + 40}'


BAD_BAGS = [_truncated, _truncated_db3, _overwritten, _overwritten_db3, _zero_bytes,
            _not_a_bag, _no_topics, _no_messages, _string_topic, _repeated_stamps,
            _garbled_metadata, _metadata_miscounts]


@pytest.mark.parametrize('make', BAD_BAGS, ids=lambda f: f.__name__.strip('_'))
def test_evaluate_refuses_a_bad_bag_in_one_line(make, good, tmp_path, capfd):
    bag, reason = make(good, tmp_path)
    before = sorted(tmp_path.rglob('*'))
    out = tmp_path / 'report'
    code = hmp(['evaluate', '--data', str(bag), '--split', 'all', '--no-model',
                '--out', str(out), '--cache-dir', str(tmp_path / 'cache')])
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1, err
    assert err[0].startswith('hmp evaluate: error: ') and str(bag) in err[0]
    assert reason in err[0], err[0]
    # Nothing written: no report directory, no staging left over.
    assert sorted(tmp_path.rglob('*')) == before


@pytest.mark.parametrize('make', BAD_BAGS, ids=lambda f: f.__name__.strip('_'))
def test_bag_player_refuses_a_bad_bag_at_startup(make, good, tmp_path, capfd):
    """The node's own entry point, in this process: exit code 1, one line on stderr."""
    bag, reason = make(good, tmp_path)
    code = bag_player.main(['--ros-args', '-p', f'bag:={bag}'])
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1, err
    assert err[0].startswith('hmp_bag_player: error: ') and str(bag) in err[0]
    assert reason in err[0], err[0]


def test_a_bag_directory_without_metadata_is_refused_with_a_way_out(good, tmp_path, context):
    bag = _copy(good['walk_dir'], tmp_path / 'lost_meta')
    (bag / 'metadata.yaml').unlink()
    with pytest.raises(HumanBagError, match=r'lost_meta: .*needs metadata.yaml; read '
                                            r'walk_dir.mcap on its own.*ros2 bag reindex'):
        read_human_bag(bag)
    with pytest.raises(BagPlayerError, match='needs metadata.yaml'):
        BagPlayer(context=context, parameter_overrides=[
            rclpy.parameter.Parameter('bag', value=str(bag))])
    # The storage file on its own is a complete bag.
    assert len(read_human_bag(bag / 'walk_dir.mcap')) == len(read_human_bag(good['walk_dir']))


def test_every_corruption_is_refused_or_reads_whole(good, tmp_path):
    """Random damage anywhere in the file: a bag error or a full read, nothing else.

    rosbags' writer stores no checksums, so a changed float inside a message
    cannot be seen; what can be seen (structure, counts, names, non-finite
    values) must be refused, and never as another exception type.
    """
    rng = np.random.default_rng(9)
    reference = read_human_bag(good['walk.mcap'])
    outcomes = {'refused': 0, 'whole': 0}
    for name in ('walk.mcap', 'walk.db3'):
        raw = good[name].read_bytes()
        for trial in range(40):
            damaged = bytearray(raw)
            if trial % 2:
                damaged = damaged[:int(rng.integers(1, len(raw) - 4096))]
            else:
                at = int(rng.integers(0, len(raw) - 64))
                damaged[at:at + 32] = rng.integers(0, 256, 32, dtype=np.uint8).tobytes()
            path = tmp_path / f'{trial}{Path(name).suffix}'
            path.write_bytes(bytes(damaged))
            try:
                recording = read_human_bag(path, warn=False)
            except HumanBagError as err:
                assert str(path) in str(err) and '\n' not in str(err)
                outcomes['refused'] += 1
                continue
            assert recording.states.shape == reference.states.shape
            assert np.isfinite(recording.states).all()
            outcomes['whole'] += 1
    assert outcomes['refused'] >= 40   # every truncation at least


# -- checkpoints ---------------------------------------------------------------------

@pytest.fixture(scope='module')
def checkpoint(tmp_path_factory):
    from tiny_checkpoint import save_tiny_checkpoint, strided_windows

    from hmp_ros.state import urdf_to_expmap

    _, states = synthesize_stamped(6.0, seed=2)
    windows = strided_windows(urdf_to_expmap(states, time_axis=0), 10).astype(np.float32)
    return save_tiny_checkpoint(tmp_path_factory.mktemp('ckpt') / 'tiny.safetensors',
                                windows, seed=0)


def _rewrite(src: Path, dst: Path, edit_config=None, edit_tensors=None) -> Path:
    """A copy of a safetensors checkpoint with its metadata or tensors edited."""
    from safetensors import safe_open
    from safetensors.torch import save_file

    with safe_open(str(src), framework='pt') as f:
        meta = dict(f.metadata())
        tensors = {k: f.get_tensor(k) for k in f.keys()}
    if edit_config:
        config = json.loads(meta['hmp_ros'])
        edit_config(config)
        meta['hmp_ros'] = json.dumps(config)
    if edit_tensors:
        edit_tensors(tensors)
    save_file(tensors, str(dst), metadata=meta)
    return dst


class _Exploit:
    """Unpickling this runs a shell command that creates ``marker``."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f'touch {self.marker}',))


def _ckpt_truncated(ckpt, d):
    raw = ckpt.read_bytes()
    (d / 'cut.safetensors').write_bytes(raw[:len(raw) * 2 // 3])
    return d / 'cut.safetensors', 'truncated or corrupt'


def _ckpt_flipped(ckpt, d):
    # One weight changed on disk: the stored digest no longer matches.
    def flip(tensors):
        name = sorted(k for k in tensors if k.startswith('model.'))[0]
        tensors[name] = tensors[name].clone()
        tensors[name].view(-1)[0] += 1.0
    return _rewrite(ckpt, d / 'flipped.safetensors', edit_tensors=flip), 'corrupt'


def _ckpt_garbage(ckpt, d):
    (d / 'noise.safetensors').write_bytes(np.random.default_rng(0).bytes(3000))
    return d / 'noise.safetensors', 'not a readable safetensors checkpoint'


def _ckpt_wrong_shapes(ckpt, d):
    edit = lambda c: c['network'].update(hidden=c['network']['hidden'] * 2)  # noqa: E731
    return _rewrite(ckpt, d / 'wide.safetensors', edit_config=edit), 'has shape'


def _ckpt_pickle(ckpt, d):
    import torch

    marker = d / 'pwned'
    torch.save({'config': '{}', 'state_dict': {}, 'payload': _Exploit(marker)}, d / 'evil.pt')
    return d / 'evil.pt', 'refused'


BAD_CHECKPOINTS = [_ckpt_truncated, _ckpt_flipped, _ckpt_garbage, _ckpt_wrong_shapes,
                   _ckpt_pickle]


@pytest.mark.parametrize('make', BAD_CHECKPOINTS, ids=lambda f: f.__name__.strip('_'))
def test_evaluate_refuses_a_bad_checkpoint_in_one_line(make, checkpoint, good, tmp_path,
                                                       capfd):
    bad, reason = make(checkpoint, tmp_path)
    before = sorted(tmp_path.rglob('*'))
    code = hmp(['evaluate', '--data', str(good['walk.mcap']), '--split', 'all',
                '--model', str(bad), '--out', str(tmp_path / 'report')])
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1, err
    assert err[0].startswith('hmp evaluate: error: ') and str(bad) in err[0]
    assert reason in err[0], err[0]
    assert sorted(tmp_path.rglob('*')) == before      # no report, and the pickle ran nothing
    assert not (tmp_path / 'pwned').exists()


@pytest.mark.parametrize('make', [_ckpt_truncated, _ckpt_pickle],
                         ids=lambda f: f.__name__.strip('_'))
@pytest.mark.parametrize('command', ['bench', 'train'])
def test_other_commands_refuse_a_bad_checkpoint(command, make, checkpoint, good, tmp_path,
                                                capfd):
    """hmp bench --model and hmp train --resume: the same one line, nothing left behind."""
    bad, reason = make(checkpoint, tmp_path)
    before = sorted(tmp_path.rglob('*'))
    out = tmp_path / 'new' / 'out'
    args = {'bench': ['bench', '--shipped-bags', '--model', str(bad), '--out', str(out)],
            'train': ['train', '--data', str(good['walk.mcap']), '--resume', str(bad),
                      '--out', str(out / 'model.safetensors'), '--max-steps', '1',
                      '--no-progress']}[command]
    code = hmp(args)
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and err[0].startswith(f'hmp {command}: error: '), err
    assert str(bad) in err[0] and reason in err[0], err[0]
    assert sorted(tmp_path.rglob('*')) == before      # not even an empty --out directory


def test_the_same_checkpoint_unedited_is_accepted(checkpoint, good, tmp_path):
    # The edits above, not the tiny model itself, are what the command refuses.
    out = tmp_path / 'report'
    assert hmp(['evaluate', '--data', str(good['walk.mcap']), '--split', 'all',
                '--model', str(checkpoint), '--out', str(out)]) == 0
    assert 'network' in json.loads((out / 'report.json').read_text())['methods']


def test_pickle_payload_is_live(tmp_path):
    """The exploit of the test above really runs code when loaded unsafely."""
    import torch

    _ckpt_pickle(None, tmp_path)
    torch.load(tmp_path / 'evil.pt', weights_only=False)
    assert (tmp_path / 'pwned').exists()


def test_subprocess_exit_code_and_stderr(checkpoint, tmp_path):
    """As a user runs it: a code-running pickle is refused, nothing runs, exit 1."""
    bad, _ = _ckpt_pickle(checkpoint, tmp_path)
    bag = write_human_bag(tmp_path / 'walk.mcap', *synthesize_stamped(SECONDS, seed=1), None)
    proc = subprocess.run([sys.executable, '-m', 'hmp_ros.cli', 'evaluate', '--data', str(bag),
                           '--split', 'all', '--model', str(bad), '--out',
                           str(tmp_path / 'report')],
                          capture_output=True, text=True, env=_env(), timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1
    assert len(lines) == 1 and str(bad) in lines[0] and 'refused' in lines[0], proc.stderr
    assert not (tmp_path / 'pwned').exists() and not (tmp_path / 'report').exists()


# -- YAML ----------------------------------------------------------------------------

BAD_CONFIGS = [
    ('weights: {goal: 1.0\nalpha: 2', 'not valid YAML at line', None),
    ('- weights\n- alpha\n', 'expected a mapping, got list', None),
    ('[]\n', 'expected a mapping, got list', None),
    ('weights:\n  goal: 1.0\n  gaol: 2.0\n', "unknown keys ['gaol']", 'weights'),
    ('weights:\n  goal: -5.0\n', 'goal must not be negative', 'weights: goal'),
    ('weights: 0\n', 'expected a mapping, got int', 'weights'),
    ('alpha: 0\n', 'alpha must be positive', 'alpha'),
    ('solver:\n  max_iterations: 0\n', 'max_iterations must be positive', 'solver'),
    ('solver:\n  damping: 1e-3\n', 'decimal point', 'solver: damping'),
    ('solver:\n  wall_time: .nan\n', 'must be finite', 'solver: wall_time'),
    ('alpha: 20.0\nalpha: 2.0\n', "duplicate key 'alpha' at line 2", None),
    ('alpha: !!python/object/apply:os.system ["true"]\n', 'not valid YAML', None),
]


@pytest.mark.parametrize('text, message, key', BAD_CONFIGS)
def test_bad_optimisation_config_names_file_and_key(text, message, key, tmp_path):
    path = tmp_path / 'optimization.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        OptimizationConfig.from_yaml(path)
    text = str(err.value)
    assert text.startswith(f'{path}: ') and '\n' not in text
    assert message in text
    if key:
        assert f'{path}: {key}' in text


def test_evaluate_refuses_a_bad_config_before_any_work(good, tmp_path, capfd):
    config = tmp_path / 'opt.yaml'
    config.write_text('weights:\n  human_robot: -1.0\n')
    before = sorted(tmp_path.rglob('*'))
    code = hmp(['evaluate', '--experiment', 'crossing', '--data', str(good['walk.mcap']),
                '--split', 'all', '--no-model', '--config', str(config),
                '--out', str(tmp_path / 'report'), '--cache-dir', str(tmp_path / 'cache')])
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1, err
    assert f'{config}: weights: human_robot must not be negative' in err[0]
    assert sorted(tmp_path.rglob('*')) == before


BAD_SCENES = [
    ('obstacles:\n  - {type: sphere, center: [0, 0, 0], radius: 1\n', 'not valid YAML at line'),
    ('- {type: sphere, center: [0, 0, 0], radius: 1}\n', 'expected a mapping'),
    ('obstacle: []\n', "unknown keys ['obstacle']"),
    ('obstacles:\n  - {name: a, type: sphere, center: [0, 0, 0], radius: -0.5}\n',
     "obstacle 0 ('a'): a: radius must be positive"),
    ('obstacles:\n  - {type: box, center: [0, 0, 0], size: [1, 0, 1]}\n', 'size y must be positive'),
    ('obstacles:\n  - {type: sphere, center: [0, 0, 0], radius: 1, radius: 2}\n',
     "duplicate key 'obstacles[0].radius'"),
    ('frame_id: 3\nobstacles: []\n', 'frame_id must be a non-empty string'),
    ('obstacles: !!python/object/apply:os.system ["true"]\n', 'not valid YAML'),
]


@pytest.mark.parametrize('text, message', BAD_SCENES)
def test_bad_scene_file_names_file_and_entry(text, message, tmp_path):
    path = tmp_path / 'scene.yaml'
    path.write_text(text)
    with pytest.raises(SceneError) as err:
        load_scene(path)
    assert str(err.value).startswith(f'{path}: ') and '\n' not in str(err.value)
    assert message in str(err.value)


def test_binary_yaml_is_refused(tmp_path):
    path = tmp_path / 'blob.yaml'
    path.write_bytes(b'\x89PNG\r\n\x1a\n\xff\xfe')
    with pytest.raises(ConfigError, match='blob.yaml: not a YAML text file'):
        OptimizationConfig.from_yaml(path)
    with pytest.raises(SceneError, match='blob.yaml: not a YAML text file'):
        load_scene(path)


# -- bag_player parameters -------------------------------------------------------

@pytest.mark.parametrize('override, message', [
    ('rate_scale:=-1.0', "'rate_scale' must be a positive number, got -1.0"),
    ('rate_scale:=0.0', "'rate_scale' must be a positive number, got 0.0"),
    ('rate_scale:=.inf', "'rate_scale' must be a positive number, got inf"),
    ('rate_scale:=2', "'rate_scale' must be a double, got int 2 (write 2.0)"),
    ('rate_scale:=fast', "'rate_scale' must be a double, got str 'fast'"),
    ('wait_for_subscribers:=-1', "'wait_for_subscribers' must be >= 0, got -1"),
    ('robot_radius:=-0.3', "'robot_radius' must be a number >= 0, got -0.3"),
    ('evaluate_grace_s:=-2.0', "'evaluate_grace_s' must be a number >= 0"),
    ('horizons_ms:=[]', "'horizons_ms' has no value"),
    ('horizons_ms:=[500.0, -1.0]', "'horizons_ms' must be a non-empty list of positive"),
    ("bag:=''", "parameter 'bag' is required"),
    ('loop:=maybe', "'loop' must be true or false, got str 'maybe'"),
])
def test_bag_player_refuses_out_of_range_parameters(override, message, good, capfd):
    code = bag_player.main(['--ros-args', '-p', f'bag:={good["walk.mcap"]}', '-p', override])
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and err[0].startswith('hmp_bag_player: error: parameter '), err
    assert message in err[0], err


def test_bag_player_missing_bag_and_unwritable_report(good, tmp_path, capfd):
    missing = tmp_path / 'absent.mcap'
    assert bag_player.main(['--ros-args', '-p', f'bag:={missing}']) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(missing) in err[0] and 'not found' in err[0]
    # A report directory that cannot be made fails at start-up, not after the replay.
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    assert bag_player.main(['--ros-args', '-p', f'bag:={good["walk.mcap"]}', '-p',
                            'evaluate:=true', '-p', f'report:={blocker}']) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f'report directory {blocker}' in err[0], err


def test_bag_player_subprocess_exit_code(good, tmp_path):
    bad, _ = _overwritten(good, tmp_path)
    proc = subprocess.run([sys.executable, '-m', 'hmp_ros_nodes.bag_player', '--ros-args',
                           '-p', f'bag:={bad}'], env=_env(), cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1
    assert len(lines) == 1 and str(bad) in lines[0] and 'corrupt' in lines[0], proc.stderr


# -- convert and synth leave nothing behind --------------------------------------------

def test_convert_of_bad_files_leaves_no_directory(tmp_path, capfd):
    source = tmp_path / 'in'
    source.mkdir()
    (source / 'a.bvh').write_text('HIERARCHY\nROOT Hips\n{\n')
    (source / 'b.bvh').write_bytes(b'\x00\x01binary')
    out = tmp_path / 'new' / 'bags'
    assert hmp(['convert', str(source), '--out', str(out)]) == 1
    err = [line for line in capfd.readouterr().err.splitlines() if 'error' in line]
    assert len(err) == 2 and all(line.startswith('hmp convert: error: ') for line in err), err
    assert str(source / 'a.bvh') in err[0] and str(source / 'b.bvh') in err[1]
    assert not (tmp_path / 'new').exists()                 # not even an empty directory
    single = tmp_path / 'deep' / 'one.mcap'
    assert hmp(['convert', str(source / 'a.bvh'), '--out', str(single)]) == 1
    assert not (tmp_path / 'deep').exists()


@pytest.mark.parametrize('args, message', [
    (['convert', 'x.bvh', '--out', 'y.mcap', '--rate', 'inf'], '--rate must be a positive'),
    (['synth', '--out', 'y.mcap', '--seconds', 'inf'], '--seconds and --rate must be positive'),
    (['synth', '--out', 'y.mcap', '--rate', '0'], '--seconds and --rate must be positive'),
    (['evaluate', '--data', 'x.mcap', '--out', 'o', '--max-windows', '0'],
     '--max-windows must be at least 1'),
])
def test_out_of_range_command_options(args, message, tmp_path, capfd, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert hmp(args) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_a_failed_evaluation_keeps_the_previous_report(tmp_path, capfd):
    """The run fails while scoring (too short for a window): the old report stays whole."""
    out = tmp_path / 'report'
    out.mkdir()
    (out / 'report.json').write_text('{"old": true}\n')
    stamps, states = synthesize_stamped(1.0, seed=0)
    short = write_human_bag(tmp_path / 'short.mcap', stamps, states,
                            HumanModel.default().to_urdf())
    assert hmp(['evaluate', '--data', str(short), '--split', 'all', '--no-model',
                '--out', str(out)]) == 1
    assert 'long enough' in capfd.readouterr().err
    assert [p.name for p in out.iterdir()] == ['report.json']
    assert json.loads((out / 'report.json').read_text()) == {'old': True}


# -- missing parts: a bag without /human/robot_description ---------------------------

def test_a_bag_without_description_warns_once_naming_the_model(good, caplog):
    with caplog.at_level(logging.WARNING, logger='hmp_ros.bag_io'):
        recording = read_human_bag(good['bare'])
    warnings = [r.getMessage() for r in caplog.records]
    assert len(warnings) == 1
    assert str(good['bare']) in warnings[0] and '/human/robot_description' in warnings[0]
    assert repr(DEFAULT_HUMAN_MODEL) in warnings[0]
    assert recording.urdf is None and recording.human_model == DEFAULT_HUMAN_MODEL
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger='hmp_ros.bag_io'):
        described = read_human_bag(good['walk.mcap'])
    assert caplog.records == [] and described.human_model == 'default_human'
    assert described.urdf is not None


def test_evaluate_records_the_default_model_in_the_report(good, tmp_path, capsys):
    out = tmp_path / 'report'
    assert hmp(['evaluate', '--data', str(good['bare']), str(good['walk.mcap']),
                '--split', 'all', '--no-model', '--out', str(out)]) == 0
    report = json.loads((out / 'report.json').read_text())
    assert report['default_human_model'] == {'model': DEFAULT_HUMAN_MODEL, 'files': ['bare']}
    assert sorted(report['files']) == ['bare', 'walk']
    assert "default human model 'default_human'" in capsys.readouterr().out
    out2 = tmp_path / 'described'
    assert hmp(['evaluate', '--data', str(good['walk.mcap']), '--split', 'all', '--no-model',
                '--out', str(out2)]) == 0
    report = json.loads((out2 / 'report.json').read_text())
    assert report['default_human_model']['files'] == []


def test_evaluate_subprocess_warns_exactly_once(good, tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'hmp_ros.cli', 'evaluate', '--data',
                           str(good['bare']), '--split', 'all', '--no-model',
                           '--out', str(tmp_path / 'r')],
                          capture_output=True, text=True, env=_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    warned = [line for line in proc.stderr.splitlines() if 'robot_description' in line]
    assert len(warned) == 1 and str(good['bare']) in warned[0], proc.stderr
    assert DEFAULT_HUMAN_MODEL in warned[0]


def test_bag_player_warns_and_its_report_records_the_model(good, tmp_path, context, capfd):
    overrides = [rclpy.parameter.Parameter('bag', value=str(good['bare'])),
                 rclpy.parameter.Parameter('evaluate', value=True),
                 rclpy.parameter.Parameter('report', value=str(tmp_path / 'live'))]
    player = BagPlayer(context=context, parameter_overrides=overrides)
    try:
        report = player.finish_evaluation()     # nothing predicted: scores nothing
    finally:
        player.destroy_node()
    warned = [line for line in capfd.readouterr().err.splitlines()
              if 'robot_description' in line]
    assert len(warned) == 1 and DEFAULT_HUMAN_MODEL in warned[0]
    assert report['human_model'] == {'model': DEFAULT_HUMAN_MODEL, 'default': True}
    saved = json.loads((tmp_path / 'live' / 'report.json').read_text())
    assert saved['human_model'] == report['human_model']
    assert [p.name for p in tmp_path.iterdir()] == ['live']     # no staging left


def test_bag_player_report_names_the_bags_own_model(good, tmp_path, context):
    overrides = [rclpy.parameter.Parameter('bag', value=str(good['walk.mcap'])),
                 rclpy.parameter.Parameter('evaluate', value=True),
                 rclpy.parameter.Parameter('report', value=str(tmp_path / 'live'))]
    player = BagPlayer(context=context, parameter_overrides=overrides)
    try:
        report = player.finish_evaluation()
    finally:
        player.destroy_node()
    assert report['human_model'] == {'model': 'default_human', 'default': False}
