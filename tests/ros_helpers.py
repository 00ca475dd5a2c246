"""Start the product's executables as real processes on an isolated DDS domain.

* :func:`isolated_env` - os.environ plus a per-session ``ROS_DOMAIN_ID`` (random in
  [100, 199], chosen once per test session and shared by every process it starts) and
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, so parallel sessions and other machines'
  nodes never see each other.
* :func:`ros2_run` - ``ros2 run PKG EXE ARGS`` (the lead's launcher in .venv, or a real
  ROS install). Without ``ros2`` on PATH it falls back to ``python -m`` on the source
  tree, except under CI (``CI=true``), where ``ros2 run`` is required.
* :class:`Proc` - a started process with its stdout/stderr in files (no pipe can fill
  up and stall it), killed with its whole process group at teardown.
* :func:`work_folder` - the folder for those files (and a bench's outputs): a given one,
  kept, or a temporary one removed at the end.
* :func:`background_job` / :func:`job_result` - a fixture body that runs a graph (mostly
  waiting on paced publishers and DDS discovery) started ahead of its tests in a background
  thread, on a DDS domain of its own, while other tests run (tests/conftest.py starts the
  jobs the collected tests use, two at a time: ``CP_TEST_BACKGROUND=N`` for N, 0 runs each
  where it is needed).
"""
from __future__ import annotations

import contextlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SRC = os.path.join(ROOT, 'ros2_ws', 'src')
_DOMAIN_ID = None

# executable -> module, for the python -m fallback
MODULES = {('cp_sim', 'bridge_pass'): 'cp_sim.bridge_pass.node',
           ('cp_sim', 'pass_listener'): 'cp_sim.bridge_pass.listener'}


def session_domain_id() -> int:
    """One random ROS_DOMAIN_ID per test session (CP_TEST_DOMAIN_ID to force one)."""
    global _DOMAIN_ID
    if _DOMAIN_ID is None:
        forced = os.environ.get('CP_TEST_DOMAIN_ID')
        _DOMAIN_ID = int(forced) if forced else random.SystemRandom().randint(100, 199)
    return _DOMAIN_ID


_THREAD = threading.local()


def domain_id() -> int:
    """The DDS domain of the processes this thread starts: a background job's own, else the
    session's."""
    return getattr(_THREAD, 'domain_id', None) or session_domain_id()


def isolated_env(**extra) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1',
               RCUTILS_COLORIZED_OUTPUT='0')
    env.pop('ROS_STATIC_PEERS', None)
    env.pop('ROS_LOCALHOST_ONLY', None)  # deprecated; conflicts with the range above
    env.update({k: str(v) for k, v in extra.items()})
    return env


def have_ros2() -> bool:
    return shutil.which('ros2') is not None


def ros2_run_cmd(package: str, executable: str, *args: str) -> tuple[list, dict]:
    """(argv, env additions) to run an executable like ``ros2 run`` does."""
    if have_ros2():
        return ['ros2', 'run', package, executable, *args], {}
    if os.environ.get('CI', '').lower() == 'true':
        raise RuntimeError('ros2 is not on PATH: run the tests through `make test` '
                           '(it sources .venv and ros2_ws/install/setup.bash)')
    module = MODULES[(package, executable)]
    path = os.pathsep.join(os.path.join(SRC, p) for p in ('cp_msgs_py', 'cp_sim',
                                                          'cp_estimator'))
    old = os.environ.get('PYTHONPATH')
    return [sys.executable, '-m', module, *args], {
        'PYTHONPATH': path + (os.pathsep + old if old else '')}


@contextlib.contextmanager
def work_folder(path, prefix: str):
    """PATH (created if needed and kept: ``--workdir``), or with None a temporary folder
    named PREFIX..., removed at the end whatever happens."""
    if path:
        os.makedirs(path, exist_ok=True)
        yield path
    else:
        with tempfile.TemporaryDirectory(prefix=prefix, ignore_cleanup_errors=True) as tmp:
            yield tmp


class Proc:
    """A running process whose output goes to files under ``workdir``."""

    def __init__(self, argv, env, workdir, name):
        self.argv, self.name = argv, name
        self.out_path = os.path.join(workdir, f'{name}.stdout')
        self.err_path = os.path.join(workdir, f'{name}.stderr')
        self._out = open(self.out_path, 'w')
        self._err = open(self.err_path, 'w')
        self.p = subprocess.Popen(argv, env=env, stdout=self._out, stderr=self._err,
                                  stdin=subprocess.DEVNULL, cwd=workdir,
                                  start_new_session=True)
        if getattr(_THREAD, 'domain_id', None) is not None:
            _JOB_PROCS.append(self)     # a background job's: stopped if the session ends first

    def wait(self, timeout: float) -> int:
        try:
            return self.p.wait(timeout=timeout)
        finally:
            self._out.flush()
            self._err.flush()

    def stdout(self) -> str:
        self._out.flush()
        with open(self.out_path) as f:
            return f.read()

    def stderr(self) -> str:
        self._err.flush()
        with open(self.err_path) as f:
            return f.read()

    def last_json(self) -> dict:
        """The last stdout line that parses as a JSON object."""
        for line in reversed(self.stdout().splitlines()):
            line = line.strip()
            if line.startswith('{'):
                try:
                    return json.loads(line)
                except ValueError:
                    continue
        raise AssertionError(f'{self.name}: no JSON line on stdout\n--- stdout\n'
                             f'{self.stdout()}\n--- stderr\n{self.stderr()}')

    def stop(self, grace: float = 3.0) -> None:
        """SIGINT, then SIGKILL the process group if it does not go."""
        if self.p.poll() is None:
            try:
                os.killpg(self.p.pid, signal.SIGINT)
                self.p.wait(timeout=grace)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(self.p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.p.wait(timeout=grace)
        self._out.close()
        self._err.close()

    def report(self) -> str:
        return (f'--- {self.name}: {" ".join(self.argv)} (rc={self.p.poll()})\n'
                f'--- stdout\n{self.stdout()[-4000:]}\n--- stderr\n{self.stderr()[-4000:]}')


class ProcGroup:
    """Starts processes on the session domain and stops all of them at the end."""

    def __init__(self, workdir):
        self.workdir = str(workdir)
        self.procs = []

    def ros2_run(self, package, executable, *args, name=None, **env_extra) -> Proc:
        argv, env_add = ros2_run_cmd(package, executable, *args)
        proc = Proc(argv, isolated_env(**env_add, **env_extra), self.workdir,
                    name or executable)
        self.procs.append(proc)
        return proc

    def ros2_run_plain(self, argv, name) -> Proc:
        """Any command (e.g. ``ros2 topic echo``) on the session domain, stopped at the end."""
        proc = Proc(list(argv), isolated_env(), self.workdir, name)
        self.procs.append(proc)
        return proc

    def stop_all(self):
        for p in reversed(self.procs):
            p.stop()

    def report(self) -> str:
        return '\n'.join(p.report() for p in self.procs)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop_all()


def wait_for_line(proc: Proc, text: str, timeout: float, stream: str = 'stderr') -> bool:
    """Poll a process's output file until ``text`` appears (or it exits / times out)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        out = proc.stderr() if stream == 'stderr' else proc.stdout()
        if text in out:
            return True
        if proc.p.poll() is not None:
            return text in (proc.stderr() if stream == 'stderr' else proc.stdout())
        time.sleep(0.05)
    return False


# --- graph runs started ahead of their tests ---------------------------------------------

_JOBS = {}        # name -> fn(workdir) -> result
_FIRST = set()    # the names of jobs started before the others (the long ones)
_FUTURES = {}     # name -> Future of a job started in the background
_JOB_PROCS = []   # the processes the jobs started
_DOMAINS = {}     # name -> the DDS domain of the job
_POOL = None


def background_job(name, first=False):
    """Register ``fn(workdir)`` (a fixture's body) as the job ``name``: see job_result.
    ``first``: started before the other jobs (a long one, whose test can wait)."""
    def register(fn):
        _JOBS[name] = fn
        if first:
            _FIRST.add(name)
        return fn
    return register


def job_domains(n: int) -> list:
    """n DDS domains in [100, 199], none the session's nor this process's own."""
    taken = {session_domain_id(), int(os.environ.get('ROS_DOMAIN_ID') or 0)}
    out, k = [], 0
    while len(out) < n:
        k += 1
        d = 100 + (session_domain_id() - 100 + 37 * k) % 100
        if d not in taken and d not in out:
            out.append(d)
    return out


def start_background(names, workdir_for, workers: int = 1) -> None:
    """Start the jobs ``names`` (in that order, those registered ``first`` before the others,
    ``workers`` at a time), each on its own DDS domain, in a folder from ``workdir_for(name)``."""
    global _POOL
    names = [n for n in names if n in _JOBS and n not in _FUTURES]
    names.sort(key=lambda n: n not in _FIRST)
    if not names or workers < 1:
        return
    if _POOL is None:
        _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix='graph-job')
    for name, domain in zip(names, job_domains(len(_DOMAINS) + len(names))[len(_DOMAINS):]):
        _DOMAINS[name] = domain
        _FUTURES[name] = _POOL.submit(_run_job, name, domain, workdir_for(name))
        if name in _FIRST:
            # a job registered first (the demo: recorder, estimator and simulator at 3x real
            # time, then a replay that must equal the live node) runs with the machine to
            # itself: beside the unit tests and another graph its recorder lost seconds of
            # IMU messages on 2 cores, and the replay then rightly disagreed
            try:
                _FUTURES[name].result()
            except Exception:   # noqa: BLE001 - reported by the job's own test
                pass


def domains_in_use() -> set:
    """The session's DDS domain, this process's own and those of the background jobs."""
    return {session_domain_id(), int(os.environ.get('ROS_DOMAIN_ID') or 0), *_DOMAINS.values()}


def _run_job(name, domain, workdir):
    _THREAD.domain_id = domain
    try:
        return _JOBS[name](workdir)
    finally:
        _THREAD.domain_id = None


def job_result(name, workdir_factory):
    """The result of job ``name``: waited for if it was started in the background (its
    exception raised here), else run now in ``workdir_factory()``."""
    future = _FUTURES.get(name)
    if future is None:
        return _JOBS[name](workdir_factory())
    return future.result()


def background_fixture(name, run, *args, first=False):
    """A module fixture ``name`` whose value is ``run(workdir, *args)``, run as the
    background job ``name`` (assign it to the name in the test module)."""
    import pytest
    background_job(name, first)(lambda work: run(work, *args))

    @pytest.fixture(scope='module', name=name)
    def fixture(tmp_path_factory):
        return job_result(name, lambda: tmp_path_factory.mktemp(name))
    return fixture


def wait_background_idle() -> None:
    """Wait for every job started in the background (a test that wants the CPU to itself)."""
    for future in list(_FUTURES.values()):
        try:
            future.result()
        except Exception:   # noqa: BLE001 - reported by the job's own test
            pass


def stop_background() -> None:
    """At the end of the session: the jobs no test waited for (it failed or was not reached)
    are cancelled, their processes stopped."""
    global _POOL
    if _POOL is None:
        return
    for future in _FUTURES.values():
        future.cancel()
    if not all(f.done() for f in _FUTURES.values()):
        for proc in list(_JOB_PROCS):
            proc.stop(grace=3.0)
    _POOL.shutdown(wait=True, cancel_futures=True)
    _POOL = None
