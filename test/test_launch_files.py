"""predictor.launch.py, demo.launch.py and config/hmp.rviz, checked without ROS launch.

``launch`` and ``launch_ros`` are not on PyPI, so the launch files are
compiled and read as syntax trees. The predictor node's parameters are read
from hmp_ros_nodes/predictor_node.py at test time: a parameter added there
and not exposed by the launch file fails here.
"""

import ast
import math
import py_compile
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PREDICTOR_LAUNCH = ROOT / 'launch' / 'predictor.launch.py'
DEMO_LAUNCH = ROOT / 'launch' / 'demo.launch.py'
NODE = ROOT / 'hmp_ros_nodes' / 'predictor_node.py'
RVIZ = ROOT / 'config' / 'hmp.rviz'

PARAMETER_TYPES = {'PARAMETER_STRING': 'str', 'PARAMETER_INTEGER': 'int',
                   'PARAMETER_DOUBLE': 'float', 'PARAMETER_BOOL': 'bool'}
# Parameters of the node at the time of writing, and the planning ones being
# added to it (with their types): all must be exposed.
KNOWN_PARAMETERS = {'model_path': 'str', 'horizon': 'int', 'rate_hz': 'float', 'optimise': 'bool',
                    'goal_key_point': 'str', 'config': 'str', 'solve_time_budget': 'float',
                    'device': 'str'}
PLANNING_PARAMETERS = {'fixed_frame': 'str', 'plan_rate_hz': 'float', 'plan_horizon': 'int',
                       'robot_urdf': 'str', 'robot_frame': 'str', 'odom_timeout': 'float',
                       'solver': 'str', 'threads': 'int', 'plan': 'bool'}


def tree(path):
    return ast.parse(path.read_text(encoding='utf-8'), str(path))


def calls(node, name):
    """Calls of ``name`` (a plain name or an attribute) below ``node``."""
    found = []
    for call in ast.walk(node):
        if isinstance(call, ast.Call):
            func = call.func
            called = func.id if isinstance(func, ast.Name) else getattr(func, 'attr', None)
            if called == name:
                found.append(call)
    return found


def keyword(call, name):
    return next((kw.value for kw in call.keywords if kw.arg == name), None)


def function(module, name):
    return next(n for n in ast.walk(module) if isinstance(n, ast.FunctionDef) and n.name == name)


def node_parameters():
    """{name: (type name, literal default or None)} of the predictor node."""
    source = NODE.read_text(encoding='utf-8')
    parameters = {}
    tree_ = ast.parse(source)
    # The node declares through _declare (declare_parameter with one-line errors).
    for call in calls(tree_, 'declare_parameter') + calls(tree_, '_declare'):
        if not (call.args and isinstance(call.args[0], ast.Constant)):
            continue
        name = call.args[0].value
        default = call.args[1] if len(call.args) > 1 else keyword(call, 'value')
        literal = default.value if isinstance(default, ast.Constant) else None
        kind = None
        for attr in ast.walk(call):
            if isinstance(attr, ast.Attribute) and attr.attr in PARAMETER_TYPES:
                kind = PARAMETER_TYPES[attr.attr]
        if kind is None and literal is not None:
            kind = type(literal).__name__
        parameters[name] = (kind, literal)
    # A declaration the syntax walk did not understand must not slip through.
    grepped = set(re.findall(r"(?:declare_parameter|_declare)\(\s*['\"](\w+)['\"]", source))
    assert grepped <= set(parameters), grepped - set(parameters)
    return parameters


def launch_arguments(module):
    """{name: default ast node} of every DeclareLaunchArgument."""
    arguments = {}
    for call in calls(module, 'DeclareLaunchArgument'):
        assert isinstance(call.args[0], ast.Constant), ast.dump(call)
        name = call.args[0].value
        assert name not in arguments, f'launch argument {name} declared twice'
        arguments[name] = keyword(call, 'default_value')
    return arguments


def passed_parameters(module):
    """{name: type name} of the typed parameters handed to the predictor node."""
    body = function(module, '_predictor_parameters')
    (typed,) = calls(body, '_typed')
    table = typed.args[1]
    assert isinstance(table, ast.Dict)
    return {k.value: v.id for k, v in zip(table.keys, table.values)}


def load_parse_argument():
    """``_parse_argument`` of predictor.launch.py, compiled on its own (no launch import)."""
    module = tree(PREDICTOR_LAUNCH)
    only = ast.Module(body=[function(module, '_parse_argument')], type_ignores=[])
    namespace = {}
    exec(compile(only, str(PREDICTOR_LAUNCH), 'exec'), namespace)
    return namespace['_parse_argument']


def node_call(module, executable):
    (call,) = [c for c in calls(module, 'Node')
               if isinstance(keyword(c, 'executable'), ast.Constant)
               and keyword(c, 'executable').value == executable]
    return call


def remapped_names(call):
    remappings = keyword(call, 'remappings')
    assert isinstance(remappings, ast.List)
    return [pair.elts[0].value for pair in remappings.elts]


# ------------------------------------------------------------------ tests
@pytest.mark.parametrize('path', [PREDICTOR_LAUNCH, DEMO_LAUNCH], ids=lambda p: p.name)
def test_launch_files_compile(path, tmp_path):
    py_compile.compile(str(path), cfile=str(tmp_path / 'compiled.pyc'), doraise=True)
    assert 'generate_launch_description' in {
        n.name for n in ast.walk(tree(path)) if isinstance(n, ast.FunctionDef)}


def test_node_parameters_are_read_from_the_node():
    parameters = node_parameters()
    for name, kind in KNOWN_PARAMETERS.items():
        assert parameters[name][0] == kind, name
    assert parameters['rate_hz'][1] == 10.0 and parameters['horizon'][1] is None  # a constant


def test_every_node_parameter_is_a_launch_argument_passed_to_the_node():
    module = tree(PREDICTOR_LAUNCH)
    arguments = launch_arguments(module)
    passed = passed_parameters(module)
    parameters = node_parameters()
    missing = sorted(set(parameters) - set(arguments))
    assert not missing, f'predictor_node parameters without a launch argument: {missing}'
    not_passed = sorted(set(parameters) - set(passed))
    assert not not_passed, f'launch arguments not passed to predictor_node: {not_passed}'
    for name, (kind, _) in parameters.items():
        assert passed[name] == kind, f'{name}: node type {kind}, launch file passes {passed[name]}'
    # and nothing is passed that is not an argument (or not a parameter at all)
    assert set(passed) <= set(arguments)
    assert set(passed) <= set(parameters) | set(PLANNING_PARAMETERS)


def test_planning_parameters_are_exposed_with_their_types():
    module = tree(PREDICTOR_LAUNCH)
    arguments, passed = launch_arguments(module), passed_parameters(module)
    for name, kind in PLANNING_PARAMETERS.items():
        assert name in arguments and passed[name] == kind, name
    defaults = {name: arguments[name].value for name in PLANNING_PARAMETERS}
    assert defaults == {'fixed_frame': '', 'plan_rate_hz': '10.0', 'plan_horizon': '60',
                        'robot_urdf': '', 'robot_frame': '', 'odom_timeout': '0.5',
                        'solver': '', 'threads': '1', 'plan': 'true'}


def test_launch_defaults_are_empty_or_the_node_defaults():
    module = tree(PREDICTOR_LAUNCH)
    arguments, passed = launch_arguments(module), passed_parameters(module)
    parse = load_parse_argument()
    kinds = {'str': str, 'int': int, 'float': float, 'bool': bool}
    for name, (kind, literal) in node_parameters().items():
        default = arguments[name]
        assert isinstance(default, ast.Constant) and isinstance(default.value, str), name
        if kind == 'str':
            assert default.value == '', f'{name}: a string default must be empty (node default)'
        elif default.value and literal is not None:
            assert parse(name, kinds[passed[name]], default.value) == literal, name


def test_argument_conversion():
    parse = load_parse_argument()
    assert parse('x', bool, 'true') is True and parse('x', bool, 'False') is False
    assert parse('x', bool, '1') is True and parse('x', bool, ' 0 ') is False
    assert parse('x', int, '60') == 60 and isinstance(parse('x', int, '60'), int)
    value = parse('x', float, '10')
    assert value == 10.0 and isinstance(value, float)  # a double parameter needs a float
    assert parse('x', str, '123') == '123'
    with pytest.raises(ValueError, match='plan:=.yes. must be true or false'):
        parse('plan', bool, 'yes')
    with pytest.raises(ValueError, match='threads:=.1.5. must be an integer'):
        parse('threads', int, '1.5')
    with pytest.raises(ValueError, match='rate_hz:=.fast. must be a number'):
        parse('rate_hz', float, 'fast')
    with pytest.raises(ValueError, match='must be a number'):
        parse('rate_hz', float, 'nan')
    assert math.isinf(parse('x', float, 'inf'))  # the node's range check refuses it


def test_predictor_node_topics_and_rviz():
    module = tree(PREDICTOR_LAUNCH)
    arguments = launch_arguments(module)
    predictor = node_call(module, 'predictor_node')
    assert keyword(predictor, 'package').value == 'hmp_ros'
    assert keyword(predictor, 'name').value == 'hmp_predictor'
    assert set(remapped_names(predictor)) == {'/human/joint_states', '/odom', '/robot/goal'}
    assert arguments['odom'].value == '/odom'
    assert arguments['joint_states'].value == '/human/joint_states'
    assert arguments['goal'].value == '/robot/goal'
    assert arguments['rviz'].value == 'false'
    # RViz's "2D Goal Pose" (/goal_pose) lands on the robot goal topic
    assert remapped_names(node_call(module, 'rviz2')) == ['/goal_pose']
    assert 'hmp.rviz' in PREDICTOR_LAUNCH.read_text()
    state_publisher = node_call(module, 'robot_state_publisher')
    assert keyword(state_publisher, 'namespace').value == 'human'


def test_demo_replays_a_bag_and_includes_the_predictor():
    module = tree(DEMO_LAUNCH)
    arguments = launch_arguments(module)
    assert {'bag', 'evaluate', 'rate_scale', 'loop', 'rviz'} <= set(arguments)
    assert arguments['evaluate'].value == 'false' and arguments['rviz'].value == 'true'
    player = node_call(module, 'bag_player')
    assert keyword(player, 'package').value == 'hmp_ros'
    (player_parameters,) = [n.value for n in ast.walk(module) if isinstance(n, ast.Assign)
                            and ast.unparse(n.targets[0]) == 'player_parameters']
    assert {k.value for k in player_parameters.keys} == {'bag', 'rate_scale', 'loop', 'evaluate'}
    node_call(module, 'robot_state_publisher')
    (include,) = calls(module, 'IncludeLaunchDescription')
    assert 'predictor.launch.py' in ast.unparse(include)


def rviz_config():
    return yaml.safe_load(RVIZ.read_text(encoding='utf-8'))


def displays(entries):
    for entry in entries:
        yield entry
        yield from displays(entry.get('Displays', []))  # groups


def test_rviz_config_shows_the_topics():
    manager = rviz_config()['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'world'
    shown = {(d['Class'].split('/')[-1],
              (d.get('Topic') or d.get('Description Topic') or {}).get('Value'))
             for d in displays(manager['Displays'])}
    assert {('Grid', None),
            ('RobotModel', '/human/robot_description'),
            ('MarkerArray', '/human/predicted_key_points'),
            ('Path', '/human/predicted_path'),
            ('Path', '/robot/planned_path'),
            ('MarkerArray', '/robot/plan_markers'),
            ('Odometry', '/odom'),
            ('Pose', '/robot/goal')} <= shown
    robot_model = next(d for d in manager['Displays'] if d['Class'].endswith('RobotModel'))
    # the description is latched (transient local) by its publishers
    assert robot_model['Description Topic']['Durability Policy'] == 'Transient Local'
    assert all(d['Enabled'] for d in displays(manager['Displays']))


def test_rviz_config_has_the_goal_pose_tool():
    tools = {t['Class'].split('/')[-1]: t for t in rviz_config()['Visualization Manager']['Tools']}
    assert tools['SetGoal']['Topic']['Value'] == '/goal_pose'  # "2D Goal Pose"
