"""bag_repair after a SIGKILL of the recorder, and on files cut at arbitrary points.

The kill test counts, from the publisher's timeline, the IMU samples published more
than 1 s before the kill and requires >= 99 % of them in the repaired bag (the
recorder flushes every 0.5 s). The repaired bag must open with rosbags and with the
mcap library, and the original bytes must be kept.
"""
import os
import shutil
import signal
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ros_helpers import ProcGroup, background_fixture  # noqa: E402
from test_recorder import start_publisher, start_recorder  # noqa: E402

pytest.importorskip('rclpy')
from cp_estimator.bags import reader as bag_io  # noqa: E402
from cp_msgs_py import imu, topics  # noqa: E402

IMU_TOPICS = (topics.BODY_IMU_TOPIC, topics.AXLE_IMU_TOPIC)


def _check_opens_everywhere(bag_dir: Path, counts: dict):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    with AnyReader([bag_dir]) as reader:
        got = {}
        for conn, _, _ in reader.messages():
            got[conn.topic] = got.get(conn.topic, 0) + 1
    assert got == {t: n for t, n in counts.items() if n}
    (mcap,) = bag_dir.glob('*.mcap')
    with open(mcap, 'rb') as f:
        reader = make_reader(f)
        assert sum(1 for _ in reader.iter_messages()) == sum(counts.values())
        schemas = {s.name: s for s in reader.get_summary().schemas.values()}
    assert 'MSG: std_msgs/Header' in schemas[topics.IMU_TYPE].data.decode()


def _killed_bag(tmp):
    """A recording SIGKILLed ~3 s into a 5 s publisher run: (bag dir, kill ns, publisher).
    (A background job, ros_helpers.background_fixture: the publisher then waits 10 s for the
    acks of the killed recorder.)"""
    with ProcGroup(tmp) as group:
        rec = start_recorder(group, tmp / 'out', 'killed')
        pub = start_publisher(group, duration=5.0)
        # the publisher starts once it sees the recorder; give it ~3 s of publishing
        deadline = time.monotonic() + 30
        mcap = tmp / 'out' / 'killed' / 'killed.mcap'
        while time.monotonic() < deadline and (not mcap.exists() or mcap.stat().st_size == 0):
            time.sleep(0.05)
        time.sleep(3.0)
        kill_ns = time.time_ns()
        os.kill(rec.p.pid, signal.SIGKILL)
        rec.wait(timeout=10)
        assert pub.wait(timeout=40) == 0, group.report()
        published = pub.last_json()
    assert not (tmp / 'out' / 'killed' / 'metadata.yaml').exists()
    pristine = tmp / 'pristine'
    shutil.copytree(tmp / 'out' / 'killed', pristine)
    return tmp / 'out' / 'killed', pristine, kill_ns, published


killed_bag = background_fixture('killed_bag', _killed_bag)


def _published_before(published, t_ns):
    return max(k for t, k in published['timeline'] if t <= t_ns)


def _sample_indices(bag_dir, published, topic):
    with bag_io.open_bag(bag_dir, strict=True) as bag:
        return {(imu.imu_stamp_z_cdr(m.data)[0] - published['t0_ns']) // published['period_ns']
                for m in bag.messages([topic])}


def test_sigkill_then_repair_recovers_99_percent(killed_bag, tmp_path):
    bag_dir, pristine, kill_ns, published = killed_bag
    with ProcGroup(tmp_path) as group:
        rep = group.ros2_run('cp_estimator', 'bag_repair', str(bag_dir))
        assert rep.wait(timeout=60) == 0, rep.report()
        result = rep.last_json()
        out = rep.stdout()
    assert result['action'] == 'repaired'
    for topic in IMU_TOPICS:
        assert f'{topic}: {result["recovered"][topic]} messages' in out
    assert (bag_dir / 'metadata.yaml').is_file()
    assert (bag_dir / 'killed.mcap.damaged').read_bytes() == (pristine / 'killed.mcap').read_bytes()
    n_before = _published_before(published, kill_ns - 1_000_000_000)
    assert n_before > 2000
    for topic in IMU_TOPICS:
        got = _sample_indices(bag_dir, published, topic)
        recovered = sum(1 for k in range(n_before) if k in got)
        print(f'{topic}: {recovered}/{n_before} samples published > 1 s before the kill '
              f'recovered ({100 * recovered / n_before:.2f} %), {len(got)} in all')
        assert recovered >= 0.99 * n_before, (topic, recovered, n_before)
    _check_opens_everywhere(bag_dir, result['recovered'])
    # a second run finds the bag intact and changes nothing
    with ProcGroup(tmp_path) as group:
        rep = group.ros2_run('cp_estimator', 'bag_repair', str(bag_dir), name='again')
        assert rep.wait(timeout=60) == 0, rep.report()
        assert 'intact' in rep.last_json()['action']


@pytest.mark.parametrize('cut_fraction', [0.37, 0.61, 0.93])
def test_repair_of_a_file_cut_inside_a_chunk(killed_bag, tmp_path, cut_fraction):
    """Truncated last chunk: every complete message before the cut is recovered."""
    _, pristine, _, _ = killed_bag
    src = tmp_path / 'cut'
    shutil.copytree(pristine, src)
    mcap = src / 'killed.mcap'
    full = bag_io.open_bag(src, full_scan=True)
    full_counts = full.counts()
    full_times = [m.log_time_ns for m in full.messages()]
    full.close()
    size = mcap.stat().st_size
    cut = int(size * cut_fraction)
    with open(mcap, 'r+b') as f:
        f.truncate(cut)
    with ProcGroup(tmp_path) as group:
        rep = group.ros2_run('cp_estimator', 'bag_repair', str(src), '--output',
                             str(tmp_path / 'fixed'))
        assert rep.wait(timeout=60) == 0, rep.report()
        result = rep.last_json()
    assert mcap.stat().st_size == cut  # --output leaves the source alone
    assert any('truncated' in p for p in result['problems'])
    # the messages recovered are exactly a prefix of the file's messages (byte order of
    # the file is receive order, flushed in time-sorted batches)
    with bag_io.open_bag(tmp_path / 'fixed', required=(), strict=True) as bag:
        times = [m.log_time_ns for m in bag.messages()]
    assert len(times) == result['total']
    assert set(times) <= set(full_times)
    # the cut loses the record it splits, plus order; in a compressed chunk (the recorder's
    # default is zstd) also the rest of the compression block it splits: zstd blocks hold at
    # most 128 KiB of records, ~400 messages of ~330 bytes
    expected = sum(full_counts.values()) * cut / size
    chunk_compression = {c.compression for s in full.scans for c in s.chunks}
    block_msgs = 0 if chunk_compression <= {''} else 128 * 1024 // 320
    assert result['total'] >= expected - 50 - block_msgs
    _check_opens_everywhere(tmp_path / 'fixed', result['recovered'])


def test_repair_bare_mcap(killed_bag, tmp_path):
    _, pristine, _, _ = killed_bag
    f = tmp_path / 'loose.mcap'
    shutil.copy(pristine / 'killed.mcap', f)
    with ProcGroup(tmp_path) as group:
        rep = group.ros2_run('cp_estimator', 'bag_repair', str(f))
        assert rep.wait(timeout=60) == 0, rep.report()
        result = rep.last_json()
    assert result['bag'].endswith('loose_repaired')
    assert f.read_bytes() == (pristine / 'killed.mcap').read_bytes()
    _check_opens_everywhere(Path(result['bag']), result['recovered'])


@pytest.mark.parametrize('kind', ['missing', 'garbage', 'empty', 'junk_dir'])
def test_repair_errors(tmp_path, kind):
    target = tmp_path / 'x'
    if kind == 'garbage':
        target.mkdir()
        (target / 'x.mcap').write_bytes(os.urandom(4000))
    elif kind == 'empty':
        target.mkdir()
        (target / 'x.mcap').write_bytes(b'')
    elif kind == 'junk_dir':
        target.mkdir()
        (target / 'readme.txt').write_text('hi')
    with ProcGroup(tmp_path) as group:
        rep = group.ros2_run('cp_estimator', 'bag_repair', str(target))
        assert rep.wait(timeout=30) == 1
        err = rep.stderr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith('bag_repair: error:'), err
    if kind == 'garbage':
        assert (target / 'x.mcap').stat().st_size == 4000
