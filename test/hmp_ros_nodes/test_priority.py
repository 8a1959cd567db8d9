"""The node's CPU priority, set in a child process (each test's own niceness)."""

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def started_at(nice: int):
    """A child's start at ``nice``: absolute, whatever this process runs at (a node
    made in this test process sets its niceness too, and children inherit it)."""
    return lambda: os.setpriority(os.PRIO_PROCESS, 0, nice)


def run(code: str, preexec=started_at(0)) -> str:
    out = subprocess.run([sys.executable, '-c', textwrap.dedent(code)], cwd=ROOT, check=True,
                         capture_output=True, text=True, preexec_fn=preexec, timeout=60)
    return out.stdout.strip()


@pytest.mark.skipif(not os.path.isdir('/proc/self/task'), reason='needs Linux /proc')
def test_every_thread_gets_the_niceness_or_a_one_line_refusal():
    out = run('''
        import os, threading, time
        from hmp_ros_nodes.priority import set_process_nice
        stop = threading.Event()
        worker = threading.Thread(target=stop.wait); worker.start()   # a thread started before
        message = set_process_nice(3)        # raising niceness needs no privilege
        nices = {os.getpriority(os.PRIO_PROCESS, int(t)) for t in os.listdir('/proc/self/task')}
        later = []
        t = threading.Thread(target=lambda: later.append(
            os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))); t.start(); t.join()
        stop.set(); worker.join()
        print(message, '|', sorted(nices), '|', later)
    ''')
    message, nices, later = (part.strip() for part in out.split('|'))
    assert message.startswith('niceness 3 set for ') and nices == '[3]' and later == '[3]'


def test_a_niceness_the_process_was_started_at_is_kept():
    out = run('''
        from hmp_ros_nodes.priority import current_nice, set_process_nice
        print(set_process_nice(-5), '|', current_nice())
    ''', preexec=started_at(7))
    message, nice = (part.strip() for part in out.split('|'))
    assert message == 'niceness 7 kept (the process was started at it)' and nice == '7'


def test_without_privilege_the_refusal_is_reported_not_raised():
    code = textwrap.dedent('''
        from hmp_ros_nodes.priority import current_nice, set_process_nice
        print(set_process_nice(-5), '|', current_nice())
    ''')
    command = [sys.executable, '-c', code]
    if os.geteuid() == 0:
        # root lowers niceness freely: run without CAP_SYS_NICE
        setpriv = shutil.which('setpriv')
        if setpriv is None:
            pytest.skip('root without setpriv: cannot drop CAP_SYS_NICE')
        command = [setpriv, '--bounding-set=-sys_nice', '--inh-caps=-sys_nice'] + command
    out = subprocess.run(command, cwd=ROOT, check=True, capture_output=True, text=True,
                         preexec_fn=started_at(0), timeout=60).stdout.strip()
    message, nice = (part.strip() for part in out.split('|'))
    assert 'refused' in message and 'CAP_SYS_NICE' in message and nice == '0'


def test_out_of_range_niceness_is_an_error():
    from hmp_ros_nodes.priority import set_process_nice
    with pytest.raises(ValueError, match='-20..19'):
        set_process_nice(25)
