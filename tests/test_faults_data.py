"""Replay (``ros2 run cp_estimator replay``) under bad data, and bounded memory.

Bad crossings are synthesised from the simulator (tests/fault_helpers.py): one bag
holds a good crossing, then one crossing with a fault, then a good one, for every
fault. Each bad crossing must give one report with valid=false, the reason and no
frequency; the good crossing after it must be analysed normally. Bag-level faults
(missing path, not a bag, garbage / truncated MCAP, no IMU topics, wrong types) must
give one clear error line and a non-zero exit; a bag damaged in the middle must yield
the crossings before the damage exactly as from the intact bag and name what was
skipped. Exports never leave the directory named. Memory: the pure segmenter +
analysis path over 20 minutes of off-bridge data and several hundred crossings.
"""
import gc
import json
import os
import shutil
import sys
import time

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import fault_helpers as fh  # noqa: E402
from fault_helpers import assert_clean_error, json_lines, reports_in, run, run_many  # noqa: E402
from ros_helpers import wait_background_idle  # noqa: E402

from cp_msgs_py import topics  # noqa: E402

pytestmark = pytest.mark.ros

SLOW = 2.0            # 15 m at 2 m/s = 7.5 s on the bridge: longer than MAX_CROSSING_S
MAX_CROSSING_S = 4.0
REASONS = {
    'nan': 'non-finite', 'inf': 'non-finite', 'out_of_order': 'out of order',
    'duplicate': 'duplicated', 'no_axle': 'no axle samples', 'no_body': 'no body samples',
    'gap': 'samples missing', 'position_stops': 'cut short', 'position_back': 'went back',
    'position_back_and_on': 'went back', 'unknown_bridge': "unknown bridge id 'unknown_bridge'",
    'too_long': 'longer than max_crossing_s',
}
FAULT_PLAN = [(fh.GOOD_SPEED, None)]
for _f in fh.FAULTS:
    FAULT_PLAN += [(fh.GOOD_SPEED, _f), (fh.GOOD_SPEED, None)]
FAULT_PLAN += [(SLOW, 'too_long'), (fh.GOOD_SPEED, None)]


def _good(report):
    return (report['valid'] is True and report['reason'] == ''
            and abs(report['f_cp_hz'] - fh.F1_HZ) < 0.3)


@pytest.fixture(scope='module')
def fault_replay(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('faults')
    plan = [(v, None if f == 'too_long' else f) for v, f in FAULT_PLAN]
    events, windows = fh.drive(plan)
    bag = fh.write_bag(str(tmp / 'faults'), events)
    res = run('cp_estimator', 'replay', bag, '--json', '-p',
              f'segmentation.max_crossing_s={MAX_CROSSING_S}', timeout=120)
    assert res.returncode == 0, res.stderr
    assert 'Traceback' not in res.stderr
    return json_lines(res.stdout), windows, res


def _check_fault(fault_replay, fault):
    reports, windows, res = fault_replay
    k = [f for _, f in FAULT_PLAN].index(fault)
    bad = reports_in(reports, windows[k])
    assert len(bad) == 1, (fault, bad)
    (r,) = bad
    assert r['valid'] is False, r
    assert r['f_cp_hz'] is None, f'a frequency from broken data: {r}'
    assert REASONS[fault] in r['reason'], r
    # the crossings before and after are analysed normally
    for j in (k - 1, k + 1):
        (good,) = reports_in(reports, windows[j])
        assert _good(good), (fault, j, good)


@pytest.mark.parametrize('fault', [f for f in fh.FAULTS if f != 'position_back_and_on']
                         + ['too_long'])
def test_bad_crossing_is_invalid_and_the_next_one_is_analysed(fault_replay, fault):
    _check_fault(fault_replay, fault)


def test_slow_reverse_then_on_is_invalid(fault_replay):
    _check_fault(fault_replay, 'position_back_and_on')


def test_every_crossing_reported_once(fault_replay):
    reports, windows, res = fault_replay
    assert len(reports) == len(FAULT_PLAN), [r['reason'] for r in reports]
    assert f'{len(FAULT_PLAN)} crossings' in res.stderr
    # a valid report always carries a frequency, an invalid one never does
    for r in reports:
        assert (r['f_cp_hz'] is not None) == r['valid'], r


# --- bag-level faults -----------------------------------------------------------------

def _small_bag(path, n=6, **kw):
    events, windows = fh.drive([(fh.GOOD_SPEED, None)] * n)
    return fh.write_bag(str(path), events, **kw), windows


def test_bag_level_errors_are_one_line_and_non_zero(tmp_path):
    good, _ = _small_bag(tmp_path / 'good', n=1)
    cases = {}
    cases['missing'] = (str(tmp_path / 'nope'), 'no such file')
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'notes.txt').write_text('hello')
    cases['not_a_bag'] = (str(tmp_path / 'junk'), 'not a bag')
    (tmp_path / 'garbage.mcap').write_bytes(os.urandom(20000))
    cases['garbage_mcap'] = (str(tmp_path / 'garbage.mcap'), 'not an MCAP')
    mcap = next(p for p in os.listdir(good) if p.endswith('.mcap'))
    cut = tmp_path / 'cut'
    shutil.copytree(good, cut)
    with open(cut / mcap, 'r+b') as f:
        f.truncate(30)
    cases['truncated_to_header'] = (str(cut), 'no readable messages')
    empty = tmp_path / 'empty'
    shutil.copytree(good, empty)
    (empty / mcap).write_bytes(b'')
    cases['empty_mcap'] = (str(empty), 'truncated')
    events, _ = fh.drive([(fh.GOOD_SPEED, None)])
    cases['no_imu'] = (fh.write_bag(str(tmp_path / 'pos_only'), events,
                                    topics_wanted={topics.POSITION_TOPIC}),
                       topics.BODY_IMU_TOPIC)
    cases['body_only'] = (fh.write_bag(str(tmp_path / 'body_only'), events,
                                       topics_wanted={topics.BODY_IMU_TOPIC,
                                                      topics.POSITION_TOPIC}),
                          topics.AXLE_IMU_TOPIC)
    cases['wrong_type'] = (fh.write_bag(str(tmp_path / 'wrong'), events,
                                        wrong_type=topics.AXLE_IMU_TOPIC),
                           'std_msgs/msg/Float64')
    pos_wrong = fh.write_bag(str(tmp_path / 'pos_wrong'), events,
                             wrong_type=topics.POSITION_TOPIC)
    cases['position_wrong_type'] = (pos_wrong, 'std_msgs/msg/Float64')
    names = list(cases)
    results = run_many([('cp_estimator', 'replay', cases[n][0]) for n in names], jobs=3)
    failures = []
    for name, res in zip(names, results):
        try:
            line = assert_clean_error(res, 'replay: error:', cases[name][1])
            assert res.stdout.strip() == '', res.stdout
            assert cases[name][0].rstrip('/').split('/')[-1] in line
        except AssertionError as exc:
            failures.append(f'{name}: {exc}')
    assert not failures, '\n\n'.join(failures)


def _replay_json(bag, *args):
    res = run('cp_estimator', 'replay', str(bag), '--json', *args, timeout=120)
    return res, json_lines(res.stdout)


def _chunks(mcap):
    from cp_estimator.bags import reader as bag_io
    scan = bag_io.McapScan(bag_io.Path(mcap), full_scan=True)
    out = [(c.offset, c.start, c.end) for c in scan.chunks]
    scan.close()
    return out


@pytest.fixture(scope='module')
def intact_bag(tmp_path_factory):
    """Six good crossings and their replay: (bag, replay's reports)."""
    bag, _ = _small_bag(tmp_path_factory.mktemp('intact') / 'bag')
    intact, want = _replay_json(bag)
    assert intact.returncode == 0 and len(want) == 6 and all(_good(r) for r in want), \
        intact.stderr
    return bag, want


@pytest.mark.parametrize('damage', ['crc', 'framing', 'truncated'])
def test_damaged_bag_yields_the_crossings_before_the_damage(intact_bag, tmp_path, damage):
    bag = str(tmp_path / 'bag')
    shutil.copytree(intact_bag[0], bag)
    want = intact_bag[1]
    (mcap,) = [os.path.join(bag, f) for f in os.listdir(bag) if f.endswith('.mcap')]
    chunks = _chunks(mcap)
    assert len(chunks) >= 6
    off, start_ns, end_ns = chunks[len(chunks) // 2]
    with open(mcap, 'r+b') as f:
        if damage == 'crc':
            f.seek(off + 300)
            f.write(os.urandom(64))
        elif damage == 'framing':
            f.seek(off)
            f.write(b'\xff' * 16)
        else:
            f.truncate(off + 5000)
    res, got = _replay_json(bag)
    assert 'Traceback' not in res.stderr
    assert res.returncode == 0, res.stderr
    skipped = [ln for ln in res.stderr.splitlines() if 'skipped damaged data' in ln]
    assert skipped, res.stderr
    assert any(str(off) in ln for ln in skipped), skipped
    by_index = {r['crossing_index']: r for r in got}
    damaged_s = (start_ns * 1e-9, (end_ns if damage != 'truncated' else 2**62) * 1e-9)
    n_before = 0
    for r in want:
        if r['t_exit'] < damaged_s[0]:
            # complete before the damage: the same numbers as from the intact bag
            assert by_index[r['crossing_index']] == r
            n_before += 1
    assert n_before >= 2
    for r in got:
        overlaps = r['t_enter'] <= damaged_s[1] and r['t_exit'] >= damaged_s[0]
        if overlaps:
            assert r['valid'] is False and r['f_cp_hz'] is None, r
        elif r['valid']:
            assert _good(r), r
    if damage != 'truncated':   # the crossings after the damaged chunk are back
        assert got[-1]['valid'] and got[-1]['t_enter'] > damaged_s[1], got[-1]


# --- exports and inputs never used unchecked -------------------------------------------

def _tree(root):
    return {os.path.join(d, f) for d, _, fs in os.walk(root) for f in fs}


@pytest.mark.parametrize('bridge_id', ['../../etc/x', '/tmp/abs_cp_fault', '..', 'a/../../b'])
def test_export_never_writes_outside_the_named_directory(tmp_path, bridge_id):
    events, _ = fh.drive([(fh.GOOD_SPEED, None)])
    events = [(t, tp, s, v, bridge_id if b is not None else None) for t, tp, s, v, b in events]
    work = tmp_path / 'work'
    (work / 'a' / 'b').mkdir(parents=True)
    bag = fh.write_bag(str(tmp_path / 'bag'), events)
    export = work / 'a' / 'b' / 'export'
    before = _tree(tmp_path)
    res = run('cp_estimator', 'replay', bag, '--json', '--export', str(export), '-p',
              f'bridges.ids={json.dumps([bridge_id])}', '-p', 'bridges.lengths_m=[15.0]',
              timeout=60)
    assert res.returncode == 0, res.stderr
    (r,) = json_lines(res.stdout)
    assert r['bridge_id'] == bridge_id and _good(r), r
    new = _tree(tmp_path) - before
    assert new, 'nothing exported'
    for path in new:
        assert os.path.dirname(os.path.realpath(path)) == os.path.realpath(export), path
    (csv,) = new
    head = open(csv).readline().strip()
    assert head == 't,body,axle,cp'


def test_export_of_two_bridges_never_overwrites(tmp_path):
    events = []
    ev, end = fh.crossing_events(0, bridge_id='a/b')
    events += ev
    ev, _ = fh.crossing_events(end + 300_000_000, bridge_id='a_b', seed=1)
    events += ev
    bag = fh.write_bag(str(tmp_path / 'bag'), events)
    export = tmp_path / 'export'
    res = run('cp_estimator', 'replay', bag, '--json', '--export', str(export), '-p',
              'bridges.ids=["a/b", "a_b"]', '-p', 'bridges.lengths_m=[15.0, 15.0]')
    assert res.returncode == 0, res.stderr
    reports = json_lines(res.stdout)
    assert [r['bridge_id'] for r in reports] == ['a/b', 'a_b'] and all(map(_good, reports))
    assert len(os.listdir(export)) == 2, os.listdir(export)


def _victim(tmp_path):
    """A bag directory whose metadata.yaml names an .mcap outside the directory."""
    real, _ = _small_bag(tmp_path / 'real', n=1)
    victim_dir = tmp_path / 'victim'
    victim_dir.mkdir()
    (mcap,) = [f for f in os.listdir(real) if f.endswith('.mcap')]
    shutil.copy(os.path.join(real, mcap), victim_dir / 'victim.mcap')
    evil = tmp_path / 'evil'
    evil.mkdir()
    meta = open(os.path.join(real, 'metadata.yaml')).read().replace(
        f'- {mcap}', '- ../victim/victim.mcap')
    assert '../victim/victim.mcap' in meta
    (evil / 'metadata.yaml').write_text(meta)
    return evil, victim_dir / 'victim.mcap'


def test_replay_refuses_metadata_paths_outside_the_bag(tmp_path):
    evil, _ = _victim(tmp_path)
    res = run('cp_estimator', 'replay', str(evil))
    assert_clean_error(res, 'replay: error:', 'victim')


def test_bag_repair_never_moves_files_outside_the_bag(tmp_path):
    evil, victim = _victim(tmp_path)
    original = victim.read_bytes()
    res = run('cp_estimator', 'bag_repair', str(evil), '--force')
    assert 'Traceback' not in res.stderr
    assert victim.read_bytes() == original
    assert sorted(os.listdir(victim.parent)) == ['victim.mcap']
    assert res.returncode != 0
    assert_clean_error(res, 'bag_repair: error:', 'outside')


def test_bag_repair_disk_full_loses_nothing(tmp_path):
    """A repair in place that cannot write its output leaves the damaged bag as it was."""
    bag, _ = _small_bag(tmp_path / 'bag', n=3)
    os.remove(os.path.join(bag, 'metadata.yaml'))       # as a killed recorder leaves it
    (mcap,) = [f for f in os.listdir(bag) if f.endswith('.mcap')]
    path = os.path.join(bag, mcap)
    with open(path, 'r+b') as f:
        f.truncate(int(os.path.getsize(path) * 0.8))     # no summary, last chunk cut
    before = {f: open(os.path.join(bag, f), 'rb').read() for f in os.listdir(bag)}
    res = run('cp_estimator', 'bag_repair', bag, fsize_limit=1024 * 1024)
    assert_clean_error(res, 'bag_repair: error:')
    assert 'File too large' in res.stderr or 'No space' in res.stderr, res.stderr
    after = {f: open(os.path.join(bag, f), 'rb').read() for f in os.listdir(bag)}
    assert after == before, sorted(after)     # no .damaged, no metadata.yaml, no temp dir
    out = tmp_path / 'unwritable'
    out.mkdir()
    out.chmod(0o500)
    try:
        res = run('cp_estimator', 'bag_repair', bag, '--output', str(out / 'fixed'))
        if os.geteuid() != 0:   # root writes anyway
            assert_clean_error(res, 'bag_repair: error:', str(out / 'fixed'))
    finally:
        out.chmod(0o700)
    res = run('cp_estimator', 'bag_repair', bag)     # with room: repaired in place
    assert res.returncode == 0, res.stderr
    result = json_lines(res.stdout)[-1]
    assert result['total'] > 0 and os.path.isfile(os.path.join(bag, 'metadata.yaml'))
    assert open(os.path.join(bag, mcap + '.damaged'), 'rb').read() == before[mcap]


def test_yaml_inputs_are_safe_loaded(tmp_path):
    marker = tmp_path / 'pwned'
    evil = f'!!python/object/apply:os.system ["touch {marker}"]\n'
    params = tmp_path / 'params.yaml'
    params.write_text('estimator:\n  ros__parameters:\n    baseline_crossings: ' + evil)
    bridges = tmp_path / 'bridges.yaml'
    bridges.write_text(evil)
    bag, _ = _small_bag(tmp_path / 'bag', n=1)
    meta = os.path.join(bag, 'metadata.yaml')
    with open(meta, 'a') as f:
        f.write(f'  evil: {evil}')
    *refused, res = run_many([
        ('cp_estimator', 'replay', bag, '--params-file', str(params)),
        ('cp_estimator', 'replay', bag, '-p', f'bridges.file={bridges}'),
        ('cp_estimator', 'estimator', '--ros-args', '-p', f'bridges.file:={bridges}'),
        ('cp_estimator', 'replay', bag),
    ], jobs=4)
    for r in refused:
        assert_clean_error(r, 'not valid YAML')
    # a damaged metadata.yaml: the bag is read from the MCAP itself, nothing executed
    assert res.returncode == 0 and 'Traceback' not in res.stderr, res.stderr
    assert 'rebuilt from the .mcap' in res.stderr or 'metadata' in res.stderr, res.stderr
    assert not marker.exists()


def test_no_unsafe_deserialisation_in_the_sources():
    import re
    bad = re.compile(r'\byaml\.load\(|\byaml\.unsafe_load|\bpickle\b|\beval\(|\bexec\(|'
                     r"YAML\(typ=['\"](unsafe|full)|\bmarshal\.loads")
    hits = []
    src = os.path.join(fh.ROOT, 'ros2_ws', 'src')
    for d, _, files in os.walk(src):
        for name in files:
            if name.endswith('.py'):
                path = os.path.join(d, name)
                for i, line in enumerate(open(path, encoding='utf-8'), 1):
                    if bad.search(line):
                        hits.append(f'{path}:{i}: {line.strip()}')
    assert not hits, '\n'.join(hits)


# --- memory: the pure segmenter + analysis path ---------------------------------------

def _segmenter():
    from cp_estimator.estimator_config import build_configs
    from cp_estimator.crossing.segmentation import CrossingSegmenter
    config = build_configs({})
    return CrossingSegmenter(config.segmenter), config


def _buffered(seg):
    return sum(len(s.samples) for s in seg.streams.values())


def test_memory_bounded_off_the_bridge():
    """20 minutes off the bridge (4.8 M IMU samples, the live node's per-sample path): the
    RSS from minute 5 to 20 grows by less than 8 MB per 54 minutes (the bound this test held
    over an hour): a leak of a byte per IMU sample fails it."""
    seg, _ = _segmenter()
    add, addp = seg.add_imu, seg.add_position
    bid = topics.DEFAULT_BRIDGE_ID
    per_s = int(topics.SAMPLE_RATE_HZ)
    margin = int(seg.config.margin_s * per_s) + 2
    rss = {}
    gc.collect()
    t = time.monotonic()
    minutes, first = 20, 5
    for minute in range(minutes):
        base = minute * 60 * per_s
        for k in range(base, base + 60 * per_s):
            st = k * fh.PERIOD_NS
            add('body', st, 9.81)
            add('axle', st, 9.81)
            if k % 10 == 0:
                addp(st, bid, -50.0)
        assert _buffered(seg) <= 2 * margin
        if minute in (first, minutes - 1):
            gc.collect()
            rss[minute] = fh.rss_bytes()
    elapsed = time.monotonic() - t
    assert seg.crossing is None and not seg.pending
    growth = rss[minutes - 1] - rss[first]
    print(f'{minutes} min off-bridge ({minutes * 0.24:.1f} M IMU samples) in {elapsed:.1f} s; '
          f'RSS growth {growth / 1e6:.2f} MB from minute {first} to {minutes}; '
          f'{_buffered(seg)} samples buffered')
    assert growth < 8e6 * (minutes - 1 - first) / 54, growth


def test_memory_bounded_over_hundreds_of_crossings():
    import tracemalloc
    # this process's own memory is measured: the session's background graph jobs, whose
    # output threads live in this process too, must be over first
    wait_background_idle()
    from cp_estimator.crossing.analysis import BaselineTracker, analyse_segment
    seg, config = _segmenter()
    baseline = BaselineTracker(config.baseline_crossings)
    x, body, axle = fh._simulated(20.0, 0)  # 0.75 s on the bridge, back to back
    body = (body + topics.STANDARD_GRAVITY).tolist()
    axle = (axle + topics.STANDARD_GRAVITY).tolist()
    xs = x.tolist()
    n = len(xs)
    bid = topics.DEFAULT_BRIDGE_ID
    add, addp = seg.add_imu, seg.add_position
    reports = []
    traced = {}
    rss = {}
    n_cross = 300
    k = 0
    t = time.monotonic()
    for c in range(n_cross):
        if c == 50:
            gc.collect()
            rss[50] = fh.rss_bytes()
            tracemalloc.start()
            traced[50] = tracemalloc.get_traced_memory()[0]
        if c in (110, 170):
            # two windows: the first takes one-off growth (a stream buffer's capacity doubling
            # once, ~0.5 MB, as the approach margin's samples first fill it); a leak grows in both
            gc.collect()
            traced[c] = tracemalloc.get_traced_memory()[0]
            if c == 170:
                tracemalloc.stop()
        for i in range(n):
            st = k * fh.PERIOD_NS
            add('body', st, body[i])
            add('axle', st, axle[i])
            if i % 10 == 0:
                for segment in addp(st, bid, xs[i]):
                    report, _ = analyse_segment(segment, config.pipeline)
                    baseline.update(report)
                    reports.append((report.valid, report.f_cp_hz))
            k += 1
    for segment in seg.flush():
        reports.append((analyse_segment(segment, config.pipeline)[0].valid, None))
    gc.collect()
    rss['end'] = fh.rss_bytes()
    elapsed = time.monotonic() - t
    n_valid = sum(1 for v, _ in reports if v)
    print(f'{n_cross} crossings in {elapsed:.1f} s ({n_valid} valid); traced growth over 60 '
          f'crossings {(traced[110] - traced[50]) / 1e3:.0f} kB, over the next 60 '
          f'{(traced[170] - traced[110]) / 1e3:.0f} kB; RSS growth from crossing 50 '
          f'to {n_cross} {(rss["end"] - rss[50]) / 1e6:.2f} MB')
    assert len(reports) == n_cross
    assert n_valid >= 0.9 * n_cross
    assert _buffered(seg) <= 2 * (int(seg.config.margin_s * 2000) + 2)
    assert not seg.pending and len(baseline._values[bid]) == config.baseline_crossings
    assert traced[170] - traced[110] < 0.5e6 and traced[110] - traced[50] < 2e6
    assert rss['end'] - rss[50] < 15e6


def test_memory_bounded_when_the_position_stream_dies_on_the_bridge():
    seg, _ = _segmenter()
    bid = topics.DEFAULT_BRIDGE_ID
    k = 0
    for i in range(-200, 4000):    # 10 m/s: on the bridge from sample 0, positions stop at 7.5 m
        st = (i + 200) * fh.PERIOD_NS
        seg.add_imu('body', st, 9.81)
        seg.add_imu('axle', st, 9.81)
        if i % 10 == 0 and i * 0.005 <= 7.5:
            seg.add_position(st, bid, i * 0.005)
        k = i + 200
    limit = int((seg.config.max_crossing_s + seg.config.margin_s) * 2000) * 2
    for j in range(k + 1, k + 1 + 10 * 60 * 2000):   # 10 minutes of IMU, no position
        st = j * fh.PERIOD_NS
        seg.add_imu('body', st, 9.81)
        seg.add_imu('axle', st, 9.81)
        if j % 100_000 == 0:
            assert _buffered(seg) <= limit, f'{_buffered(seg)} samples buffered'
    assert seg.crossing is None


def test_good_crossing_with_the_position_stream_lagging_the_imu():
    """The same good crossing, position messages delivered 1.5 s (stamps) after the IMU."""
    from cp_estimator.crossing.analysis import analyse_segment
    seg, config = _segmenter()
    events, _ = fh.drive([(fh.GOOD_SPEED, None)] * 2)
    lag = int(1.5e9)
    order = sorted(events, key=lambda e: e[0] + (lag if e[1] == topics.POSITION_TOPIC else 0))
    out = []
    for _, topic, stamp, value, bridge_id in order:
        if topic == topics.POSITION_TOPIC:
            out += seg.add_position(stamp, bridge_id, value)
        else:
            seg.add_imu('body' if topic == topics.BODY_IMU_TOPIC else 'axle', stamp,
                        value + topics.STANDARD_GRAVITY)
    out += seg.flush()
    reports = [analyse_segment(s, config.pipeline)[0] for s in out]
    assert [(r.valid, r.reason) for r in reports] == [(True, '')] * 2
