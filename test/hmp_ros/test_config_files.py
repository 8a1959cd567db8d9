"""The shipped configuration files stay loadable and in sync with the code."""

import ast
from pathlib import Path

import numpy as np

from hmp_ros.kinematics import HumanModel
from hmp_ros.resources import config_path
from hmp_ros.skeleton import DEFAULT_OFFSETS

ROOT = Path(__file__).resolve().parents[2]


def test_default_human_urdf_is_the_default_adult():
    text = config_path('human.urdf').read_text()
    assert text == HumanModel.default().to_urdf()
    human = HumanModel.from_urdf_string(text)
    for joint, offset in DEFAULT_OFFSETS.items():
        np.testing.assert_allclose(human.offsets[joint], offset)


def test_launch_files_parse_and_name_installed_executables():
    setup = (ROOT / 'setup.py').read_text()
    for launch in (ROOT / 'launch').glob('*.launch.py'):
        tree = ast.parse(launch.read_text(), str(launch))
        names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert 'generate_launch_description' in names, launch
        executables = [kw.value.value for n in ast.walk(tree) if isinstance(n, ast.Call)
                       for kw in n.keywords if kw.arg == 'executable']
        for exe in executables:
            assert exe in ('robot_state_publisher', 'rviz2') or f'{exe} = ' in setup, exe
