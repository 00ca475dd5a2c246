"""Bad parameters and arguments, for every executable, through ``ros2 run``.

Each case must give one clear line on stderr naming the parameter, the value and the
allowed range, a non-zero exit and no Python traceback (tests/fault_helpers.py:
assert_clean_error). The runs are short (start-up, then the refusal), so each
executable's cases run a few at a time.
"""
import os
import sys
from concurrent.futures import ThreadPoolExecutor

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from fault_helpers import assert_clean_error, run, run_many  # noqa: E402

pytestmark = pytest.mark.ros


def _files(tmp_path):
    missing = str(tmp_path / 'no_such.yaml')
    malformed = tmp_path / 'malformed.yaml'
    malformed.write_text('node:\n  ros__parameters:\n    speed_mps: [1, \n')
    return missing, str(malformed)


def _check_all(results, cases):
    failures = []
    for (name, _args, needles, *opt), res in zip(cases, results):
        try:
            assert_clean_error(res, *needles, one_line=not opt or opt[0])
        except AssertionError as exc:
            failures.append(f'--- {name}: {exc}')
    assert not failures, '\n'.join(failures)


# --- cp_sim bridge_pass --------------------------------------------------------------

def test_bridge_pass_bad_parameters(tmp_path):
    missing, malformed = _files(tmp_path)
    unknown_in_file = tmp_path / 'unknown.yaml'
    unknown_in_file.write_text('bridge_pass:\n  ros__parameters:\n    speed_mps: 1.0\n'
                               '    sped_mps: 2.0\n')
    ros = ['--ros-args', '-p']
    cases = [
        ('negative speed', ros + ['speed_mps:=-1.0'], ['speed_mps=-1.0', '[0.01, 100]']),
        ('zero speed', ros + ['speed_mps:=0.0'], ['speed_mps=0.0', '[0.01, 100]']),
        ('negative speed in list', ros + ['speeds_mps:=[1.0, -2.0]'],
         ['speeds_mps', '-2.0', '[0.01, 100]']),
        ('zero body mass', ros + ['body_mass_kg:=0.0'], ['body_mass_kg=0.0', '(0, inf]']),
        ('negative axle mass', ros + ['axle_mass_kg:=-1100.0'],
         ['axle_mass_kg=-1100.0', '(0, inf]']),
        ('zero suspension stiffness', ros + ['suspension_stiffness_n_per_m:=0.0'],
         ['suspension_stiffness_n_per_m=0.0', '(0, inf]']),
        ('negative tyre stiffness', ros + ['tyre_stiffness_n_per_m:=-3.5e6'],
         ['tyre_stiffness_n_per_m=-3500000.0', '(0, inf]']),
        ('zero bridge length', ros + ['bridge_length_m:=0.0'],
         ['bridge_length_m=0.0', '(0, 500]']),
        ('zero elements', ros + ['bridge_n_elements:=0'], ['bridge_n_elements=0', '[2, 2000]']),
        ('zero inertia', ros + ['bridge_inertia_m4:=0.0'], ['bridge_inertia_m4=0.0', '(0, inf]']),
        ('crack at the support', ros + ['crack_location:=1.0'],
         ['crack_location=1.0', '(0, 1)']),
        ('crack location 0', ros + ['crack_location:=0.0'], ['crack_location=0.0', '(0, 1)']),
        ('crack depth 1', ros + ['crack_depth:=1.0'], ['crack_depth=1.0', '[0, 1)']),
        ('negative crack depth', ros + ['crack_depth:=-0.1'], ['crack_depth=-0.1', '[0, 1)']),
        ('unknown roughness', ros + ['roughness_class:=Z'],
         ["roughness_class='Z'", 'one of A, B, C']),
        ('negative wheel', ros + ['wheel_diameter_m:=-0.8'],
         ['wheel_diameter_m=-0.8', '[0.05, 5]']),
        ('negative real-time factor', ros + ['real_time_factor:=-1.0'],
         ['real_time_factor=-1.0', '[0, 1000]']),
        ('wrong type', ros + ['speed_mps:=fast'], ["speed_mps='fast'", 'a number']),
        ('unknown parameter', ros + ['sped_mps:=2.0'], ['unknown parameter', 'sped_mps']),
        ('unknown parameter in file', ['--ros-args', '--params-file', str(unknown_in_file)],
         ['unknown parameter', 'sped_mps']),
        ('missing params file', ['--ros-args', '--params-file', missing],
         ['bridge_pass: error:', missing]),
        ('malformed params file', ['--ros-args', '--params-file', malformed],
         ['bridge_pass: error:', malformed]),
        ('stray argument', ['fast'], ['bridge_pass: error:', "'fast'"], False),
    ]
    results = run_many([('cp_sim', 'bridge_pass', *c[1]) for c in cases], jobs=3)
    _check_all(results, cases)


def test_bridge_pass_bad_sensor_and_vehicle_parameters():
    """The contract v2 / realism parameters: one line naming parameter, value, range."""
    ros = ['--ros-args', '-p']
    cases = [
        ('unknown vehicle', ros + ['vehicle_model:=truck'],
         ["vehicle_model='truck'", 'one of quarter_car, sprung_mass, half_car']),
        ('zero wheelbase', ros + ['wheelbase_m:=0.0'], ['wheelbase_m=0.0', '(0, 50]']),
        ('zero dynamic index', ros + ['pitch_dynamic_index:=0.0'],
         ['pitch_dynamic_index=0.0', '(0, 10]']),
        ('IMU rate too low', ros + ['imu_rate_hz:=[5.0]'], ['imu_rate_hz', '5.0', '[10, 4000]']),
        ('three IMU rates', ros + ['imu_rate_hz:=[500.0, 500.0, 500.0]'],
         ['imu_rate_hz', 'must have 1, 2 or 4 value(s)']),
        ('clock offset', ros + ['imu_clock_offset_s:=[20.0]'],
         ['imu_clock_offset_s', '20.0', '[-10, 10]']),
        ('negative jitter', ros + ['imu_jitter_s:=[-0.001]'], ['imu_jitter_s', '-0.001', '[0, 0.01]']),
        ('drop everything', ros + ['imu_drop_probability:=[1.0]'],
         ['imu_drop_probability', '1.0', '[0, 0.9]']),
        ('mount on its side', ros + ['imu_mount_pitch_deg:=[90.0]'],
         ['imu_mount_pitch_deg', '90.0', '[-45, 45]']),
        ('negative wander', ros + ['wheel_path_wander_m:=-1.0'],
         ['wheel_path_wander_m=-1.0', '[0, 2]']),
        ('negative position error', ros + ['position_error_m:=-1.0'],
         ['position_error_m=-1.0', '[0, 50]']),
        ('one-sided speed range', ros + ['speed_range_mps:=[5.0]'],
         ['speed_range_mps', 'must have 0 or 2 value(s)']),
        ('reversed speed range', ros + ['speed_range_mps:=[5.0, 1.0]'],
         ['speed_range_mps=[5.0, 1.0]', 'lo <= hi']),
        ('crack depths per pass', ros + ['crack_depths:=[0.2, 0.3]'],
         ['crack_depths=[0.2, 0.3]', '1 pass(es)']),
        ('crack depth 1 in a list', ros + ['crack_depths:=[1.0]'], ['crack_depths', '1.0', '[0, 1)']),
        ('slow GNSS', ros + ['fix_rate_hz:=0.5'], ['fix_rate_hz=0.5', '0 (off) or in [1, 20]']),
        ('fast GNSS', ros + ['fix_rate_hz:=30.0'], ['fix_rate_hz=30.0', '[0, 20]']),
        ('negative GNSS noise', ros + ['fix_noise_m:=-2.0'], ['fix_noise_m=-2.0', '[0, 100]']),
        ('anchor at the pole', ros + ['geo_anchor:=[95.0, 0.0]'], ['geo_anchor', '95.0']),
        ('anchor without lon', ros + ['geo_anchor:=[53.0]'], ['geo_anchor', 'must have 2 value(s)']),
        ('heading 360', ros + ['bridge_heading_deg:=360.0'], ['bridge_heading_deg=360.0', '[0, 360)']),
        ('no position at all', ros + ['publish_position:=false'],
         ['publish_position=False', 'fix_rate_hz']),
        ('negative realism seed', ros + ['realism_seed:=-1'], ['realism_seed=-1', '[0, 2147483647]']),
    ]
    results = run_many([('cp_sim', 'bridge_pass', *c[1]) for c in cases], jobs=3)
    _check_all(results, cases)


# --- cp_sim modes ----------------------------------------------------------------------

def test_modes_bad_arguments():
    cases = [
        ('negative length', ['--length', '-1'], ['--length -1.0', '> 0']),
        ('zero elements', ['--n-elements', '0'], ['--n-elements 0', '[2, 2000]']),
        ('crack at the support', ['--crack-location', '1.0', '--crack-depth', '0.2'],
         ['--crack-location 1.0', '(0, 1)']),
        ('crack depth 1', ['--crack-depth', '1.0'], ['--crack-depth 1.0', '[0, 1)']),
        ('zero density', ['--density', '0'], ['--density 0.0', '> 0']),
        ('negative stiffness', ['--youngs-modulus', '-35e9'], ['--youngs-modulus', '> 0']),
        ('nan length', ['--length', 'nan'], ['--length nan', 'finite']),
        ('zero modes', ['--n-modes', '0'], ['--n-modes 0', '[1, 40]']),
        ('unknown flag', ['--bogus', '3'], ['modes: error:', '--bogus']),
        ('not a number', ['--length', 'long'], ['modes: error:', "'long'"]),
    ]
    results = run_many([('cp_sim', 'modes', *c[1]) for c in cases], jobs=3)
    _check_all(results, cases)


# --- cp_sim study (being written: bad flags only) -------------------------------------

def test_study_bad_arguments(tmp_path):
    from ros_helpers import have_ros2
    if not have_ros2():
        pytest.skip('study runs through ros2 run only')
    missing, malformed = _files(tmp_path)
    unknown = tmp_path / 'unknown.yaml'
    unknown.write_text('speedz: [1.0]\n')
    out = ['--out', str(tmp_path / 'out')]
    cases = [
        ('negative speed', out + ['--speeds', '-1'], ['--speeds -1', '[0.1, 40]']),
        ('zero speed', out + ['--speeds', '1,0'], ['--speeds', '0', '[0.1, 40]']),
        ('crack depth 1', out + ['--depths', '1.0'], ['--depths 1', '[0, 0.9]']),
        ('location outside', out + ['--locations', '1.5'], ['--locations 1.5', '[0.05, 0.95]']),
        ('negative wheel', out + ['--wheel-diameter', '-0.8'],
         ['--wheel-diameter -0.8', '[0.05, 5]']),
        ('unknown wheel model', out + ['--wheel', 'square'], ['--wheel square', 'one of']),
        ('missing config', out + ['--config', missing], ['--config', missing]),
        ('malformed config', out + ['--config', malformed], ['--config', 'not valid YAML']),
        ('unknown config key', out + ['--config', str(unknown)], ["unknown key 'speedz'"]),
        ('no --out', ['--speeds', '1'], ['study: error:', '--out']),
    ]
    results = run_many([('cp_sim', 'study', *c[1]) for c in cases], jobs=3)
    _check_all(results, cases)
    assert not (tmp_path / 'out' / 'results.json').exists()


# --- cp_estimator estimator / replay (one parameter table) ----------------------------

def _estimator_cases():
    return [
        ('negative axle mass', 'vehicle.axle_mass_kg', -1100.0,
         ['vehicle.axle_mass_kg=-1100.0', '> 0']),
        ('zero tyre stiffness', 'vehicle.tyre_stiffness_n_per_m', 0.0,
         ['vehicle.tyre_stiffness_n_per_m=0.0', '> 0']),
        ('negative bridge length', 'bridges.lengths_m', [-15.0],
         ["'sim_bridge'=-15.0", 'positive']),
        ('sampling rate below the band', 'segmentation.sample_rate_hz', 20.0,
         ['segmentation.sample_rate_hz=20.0', 'Nyquist']),
        ('band beyond Nyquist', 'spectrum.band_high_hz', 5000.0,
         ['spectrum.band_high_hz=5000.0', 'Nyquist frequency 1000']),
        ('unknown formula', 'pipeline.formula', 'eq99', ["formula='eq99'", 'eq5']),
        ('zero max crossing', 'segmentation.max_crossing_s', 0.0,
         ['segmentation.max_crossing_s=0.0', 'positive']),
        ('unknown parameter', 'vehicle.axel_mass_kg', 1.0,
         ["unknown parameter 'vehicle.axel_mass_kg'"]),
    ]


def _ros_value(v):
    return str(v) if not isinstance(v, str) else v


def test_estimator_bad_parameters(tmp_path):
    # the parameter table is shared with replay (tested in full there): a sample here
    cases = [(name, ['--ros-args', '-p', f'{p}:={_ros_value(v)}'], needles)
             for name, p, v, needles in _estimator_cases()
             if name in ('negative axle mass', 'sampling rate below the band',
                         'unknown parameter')]
    cases += [
        ('negative idle timeout', ['--ros-args', '-p', 'idle_timeout_s:=-1.0'],
         ['idle_timeout_s=-1.0', '> 0']),
        ('negative heap reserve', ['--ros-args', '-p', 'heap_reserve_mb:=-1'],
         ['heap_reserve_mb=-1', '[0, 1024]']),
        ('missing bridges file', ['--ros-args', '-p', f'bridges.file:={tmp_path}/b.yaml'],
         ['bridges.file', 'no such file']),
    ]
    results = run_many([('cp_estimator', 'estimator', *c[1]) for c in cases], jobs=3,
                       timeout=25)
    _check_all(results, cases)


def test_replay_bad_parameters(tmp_path):
    missing, malformed = _files(tmp_path)
    unknown_in_file = tmp_path / 'unknown.yaml'
    unknown_in_file.write_text('estimator:\n  ros__parameters:\n    vehicle:\n'
                               '      axel_mass_kg: 1.0\n')
    wrong_node = tmp_path / 'wrong_node.yaml'
    wrong_node.write_text('recorder:\n  ros__parameters:\n    output_dir: x\n')
    bag = str(tmp_path / 'no_bag_needed')   # parameters are checked before the bag
    cases = [(name, [bag, '-p', f'{p}={v}'], ['replay: error:'] + needles)
             for name, p, v, needles in _estimator_cases()]
    cases += [
        ('wrong type', [bag, '-p', 'vehicle.axle_mass_kg=heavy'],
         ["vehicle.axle_mass_kg='heavy'", 'float']),
        ('missing params file', [bag, '--params-file', missing], [missing, 'no such file']),
        ('malformed params file', [bag, '--params-file', malformed], [malformed, 'not valid YAML']),
        ('unknown name in params file', [bag, '--params-file', str(unknown_in_file)],
         ["unknown parameter 'vehicle.axel_mass_kg'"]),
        ('params file for another node', [bag, '--params-file', str(wrong_node)],
         ["no 'estimator: ros__parameters:' section"]),
        ('-p without =', [bag, '-p', 'vehicle.axle_mass_kg'], ['vehicle.axle_mass_kg', 'NAME=VALUE']),
        ('unknown flag', [bag, '--bogus'], ['error:', '--bogus'], False),
        ('no bag', [], ['error:', 'bag'], False),
    ]
    results = run_many([('cp_estimator', 'replay', *c[1]) for c in cases], jobs=3)
    _check_all(results, cases)
    assert not os.path.exists(bag)


# --- cp_estimator recorder ---------------------------------------------------------------

def test_recorder_bad_parameters(tmp_path):
    out = ['-p', f'output_dir:={tmp_path}/out']
    cases = [
        ('negative flush period', ['--ros-args', *out, '-p', 'flush_period_s:=-1.0'],
         ['flush_period_s', '-1.0', '[0.01, 1]']),
        ('zero discovery period', ['--ros-args', *out, '-p', 'discovery_period_s:=0.0'],
         ['discovery_period_s', '0.0', '[0.05, 10]']),
        ('zero batch', ['--ros-args', *out, '-p', 'max_batch:=0'], ['max_batch', '0', '>= 1']),
        ('bag name with a path', ['--ros-args', *out, '-p', 'bag_name:=../escape'],
         ['bag_name', '../escape', 'plain directory name']),
        ('wrong type', ['--ros-args', *out, '-p', 'flush_period_s:=soon'],
         ['flush_period_s', 'soon']),
        ('stray argument', ['now'], ['recorder: error:', 'now'], False),
    ]
    results = run_many([('cp_estimator', 'recorder', *c[1]) for c in cases], jobs=3,
                       timeout=25)
    _check_all(results, cases)
    assert not (tmp_path / 'escape').exists()
    assert not os.path.exists(tmp_path / 'out') or not os.listdir(tmp_path / 'out')


# Cases a node currently accepts (it then runs until killed): started together, so
# their time-outs overlap.
def _slow_cases(tmp_path):
    missing, malformed = _files(tmp_path)
    out = ['-p', f'output_dir:={tmp_path}/out']
    return {
        'estimator': [
            ('wrong type', ['--ros-args', '-p', 'vehicle.axle_mass_kg:=heavy'],
             ['vehicle.axle_mass_kg', 'heavy']),
            ('missing params file', ['--ros-args', '--params-file', missing], [missing]),
            ('malformed params file', ['--ros-args', '--params-file', malformed], [malformed]),
            ('stray argument', ['fast'], ["'fast'"], False),  # usage line + error line
        ],
        'recorder': [
            ('unknown parameter', ['--ros-args', *out, '-p', 'flush_period:=0.5'],
             ['flush_period']),
            ('missing params file', ['--ros-args', '--params-file', missing], [missing]),
            ('malformed params file', ['--ros-args', '--params-file', malformed], [malformed]),
        ],
    }


@pytest.fixture(scope='module', autouse=True)
def slow_results(tmp_path_factory):
    """Started with the module's first test, collected by the last ones: the runs that
    wait for their time-out overlap with the other tests."""
    tmp = tmp_path_factory.mktemp('slow')
    cases = _slow_cases(tmp)
    flat = [(exe, c) for exe in cases for c in cases[exe]]
    pool = ThreadPoolExecutor(max_workers=len(flat))
    # (each refuses and exits: 30 s is for seven start-ups at once on a loaded machine)
    futures = [pool.submit(run, 'cp_estimator', exe, *c[1], timeout=30) for exe, c in flat]

    def results(exe):
        picked = [(c, f) for (e, c), f in zip(flat, futures) if e == exe]
        return [c for c, _ in picked], [f.result() for _, f in picked]
    yield results
    pool.shutdown(wait=True)


def test_estimator_bad_types_files_and_arguments(slow_results):
    cases, results = slow_results('estimator')
    _check_all(results, cases)


def test_recorder_unknown_parameter_and_bad_files(slow_results):
    cases, results = slow_results('recorder')
    _check_all(results, cases)


# --- cp_estimator bag_repair ---------------------------------------------------------------

def test_bag_repair_bad_arguments(tmp_path):
    missing, _ = _files(tmp_path)
    (tmp_path / 'exists').mkdir()
    (tmp_path / 'exists' / 'keep.txt').write_text('keep')
    bag = str(tmp_path / 'bag')
    cases = [
        ('no bag', [], ['bag_repair: error:', 'bag']),
        ('unknown flag', [bag, '--bogus'], ['bag_repair: error:', '--bogus']),
        ('output exists', [bag, '--output', str(tmp_path / 'exists')],
         ['--output', 'exists already']),
        ('missing bag', [bag], ['bag_repair: error:', bag, 'no such file']),
        ('malformed ros args', ['--ros-args', '--params-file', missing, '--', bag],
         ['bag_repair: error:', missing]),
    ]
    results = run_many([('cp_estimator', 'bag_repair', *c[1]) for c in cases], jobs=3)
    _check_all(results, cases)
    assert (tmp_path / 'exists' / 'keep.txt').read_text() == 'keep'
