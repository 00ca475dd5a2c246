#!/usr/bin/env bash
# `make bench`: every benchmark, one JSON document on stdout ({"headline": ..., "benches": ...}).
# Runs inside the sourced environment (.venv + ros2_ws/install/setup.bash); progress and the
# benches' own logs go to stderr. Total ~7-9 min on the 2-core dev machine.
# headline.issue = the performance issue's table: per figure target, before (as filed) and
# measured (medians of the benches below; the dense solver is timed in the same bench_sim run).
#   BENCH_QUICK=1 make bench     shorter graph runs (1 RTF-1 run + quick passes)
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="$(mktemp -d "${TMPDIR:-/tmp}/cp_bench.XXXXXX")"
trap 'rm -rf "$OUT"' EXIT
cd "$ROOT"

# each bench: NAME TIMEOUT_S CMD... ; SIGINT on timeout so the benches' finally blocks stop
# the process groups they started (SIGKILL 15 s later if that hangs)
run() {
  local name=$1 limit=$2; shift 2
  local t0=$SECONDS
  echo "bench.sh: $name ..." >&2
  timeout -s INT -k 15 "$limit" "$@" >"$OUT/$name.json" 2>"$OUT/$name.err"
  local rc=$?
  echo "$rc $((SECONDS - t0))" >"$OUT/$name.rc"
  echo "bench.sh: $name rc=$rc in $((SECONDS - t0)) s" >&2
  [ "$rc" = 0 ] || tail -n 5 "$OUT/$name.err" >&2
}

GRAPH_ARGS=(--runs 2)
TRANSPORT_ARGS=(--quick --subscriber listener)  # the textbook subscriber: bench_graph --ablations
if [ "${BENCH_QUICK:-0}" = 1 ]; then GRAPH_ARGS=(--runs 1 --quick --steady-passes 2); TRANSPORT_ARGS=(--quick --subscriber listener); fi

run sim       180  python bench/bench_sim.py --quick
run study     240  python bench/bench_study.py
run publish   180  python bench/bench_publish.py --quick --reps 2
run pipeline   60  python bench/bench_pipeline.py
run transport 150  python bench/bench_transport.py "${TRANSPORT_ARGS[@]}"
run recorder  120  python bench/bench_recorder.py --quick
if [ -f bench/bench_replay.py ]; then run replay 90 python bench/bench_replay.py; fi
run startup   120  python bench/bench_startup.py --repeats 5 --pipeline-rounds 1
run graph     360  python bench/bench_graph.py "${GRAPH_ARGS[@]}"
run vehicles  300  python bench/bench_vehicles.py $([ "${BENCH_QUICK:-0}" = 1 ] && echo --quick)

python - "$OUT" <<'PY'
import json, os, sys
out = sys.argv[1]
benches, meta = {}, {}
for name in ('sim', 'study', 'publish', 'pipeline', 'transport', 'recorder', 'replay', 'startup',
             'graph', 'vehicles'):
    if not os.path.exists(os.path.join(out, name + '.rc')):
        continue
    rc, wall = open(os.path.join(out, name + '.rc')).read().split()
    meta[name] = {'rc': int(rc), 'wall_s': int(wall)}
    text = open(os.path.join(out, name + '.json')).read()
    try:
        benches[name] = json.loads(text)
    except ValueError:
        # JSON lines: the last line that parses
        for line in reversed(text.splitlines()):
            try:
                benches[name] = json.loads(line)
                break
            except ValueError:
                continue
    if name not in benches:
        err = open(os.path.join(out, name + '.err')).read()
        benches[name] = {'error': f'rc={rc}, no JSON', 'stderr_tail': err[-1500:]}

def get(d, *path):
    for p in path:
        if not isinstance(d, dict) or p not in d:
            return None
        d = d[p]
    return d

s = benches.get('sim', {})
st = benches.get('study', {})
pb = benches.get('publish', {})
gh = get(benches.get('graph'), 'headline') or {}
single_s = get(s, 'single', 'warm_s')
dense_s = get(s, 'dense_yardstick', 'default_crossing_s_scaled')
issue = {
    'single_crossing_simulate_s': {
        'what': 'one default 2 m/s crossing (30 k steps), simulate(), median (bench_sim); measured = '
                'the scenario again (module caches hit, as the issue\'s before was measured), '
                'cold_caches_s = a scenario never seen (road envelope tabulated: most of it)',
        'target': 0.05, 'target_ratio_vs_dense': 30, 'before': 0.24, 'before_ratio_vs_dense': 6,
        'measured': single_s,
        'measured_ratio_vs_dense': get(s, 'dense_yardstick', 'ratio_dense_over_simulate_warm'),
        'dense_yardstick': {'steps_per_s': get(s, 'dense_yardstick', 'steps_per_s'),
                            'default_crossing_s': dense_s},
        'cold_caches_s': get(s, 'single', 'cold_s'),
        'cold_ratio_vs_dense': get(s, 'dense_yardstick', 'ratio_dense_over_simulate_cold'),
        'first_call_fresh_process_s': get(s, 'first_call'),
        'stages_cold_s': get(s, 'single', 'stages_cold_s')},
    'default_study_s': {
        'what': 'study --out DIR, default grid, figures included, fresh process (bench_study)',
        'target': 10, 'before': '23-27', 'measured': get(st, 'this', 'wall_s_median'),
        'cpu_s': get(st, 'this', 'cpu_s_median')},
    'batch_100_steps_per_s': {
        'what': '100 crossings through simulate_batch, all in, caches cleared (bench_sim)',
        'target': 1000000, 'before': 256000, 'measured': get(s, 'batch', 'steps_per_s'),
        'loop_only': get(s, 'batch', 'loop_only_steps_per_s'), 'stages_s': get(s, 'batch', 'stages_s')},
    'replay_demo_bag_x_real_time': {
        'what': 'replay of a recorded crossing bag as a fresh process (bench_graph); '
                'in-process replay_bag (bench_replay)',
        'target': 100, 'before': 24, 'measured': gh.get('replay_x_realtime_process'),
        'in_process_median': get(benches.get('replay'), 'x_real_time_median'),
        # a replay that reads nothing (--help), as a user starts it: the floor under this figure
        'process_floor_s': get(benches.get('startup'), 'entry_s', 'ros2 run cp_estimator replay --help'),
        'process_floor_parts_s': get(benches.get('startup'), 'entry_s')},
    'exit_to_report_latency_ms': {
        'what': 'exit position published -> crossing report received, live graph at RTF 1 (bench_graph)',
        'target': '<= 30 quiet, <= 100 under load', 'before': '90-99 quiet',
        'measured': gh.get('exit_to_report_latency_ms'),
        'steady_state': (gh.get('steady_latency_ms') or {}).get('after_the_first'),
        'steady_state_what': 'the same, crossings 2..N of one run of N (a long-running estimator)'},
    'highest_lossless_rtf': {
        'what': 'highest lossless real-time factor, bridge_pass -> recommended raw subscriber '
                '(bench_transport sweep 1,2,3,5,8,13,...)',
        'target': 10, 'before': 6, 'before_simulator_ceiling': 6.8,
        'measured': get(t, 'subscribers', 'listener', 'highest_lossless_rtf')
                    if (t := benches.get('transport', {})) else None,
        'graph_sweep': gh.get('highest_lossless_rtf'),
        'simulator_ceiling': {'no_subscriber': get(pb, 'headline', 'highest_rtf_no_subscriber'),
                              'one_raw_subscriber': get(pb, 'headline', 'highest_rtf_raw_subscriber'),
                              'one_raw_subscriber_lossless': get(pb, 'headline', 'raw_subscriber_lossless')}},
}
h = {'issue': issue}
h['sim_steps_per_s'] = {'single': get(s, 'single', 'steps_per_s'),
                        'batch': get(s, 'batch', 'steps_per_s'),
                        'targets': {'single': 600000, 'batch': 1000000}}
p = benches.get('pipeline', {})
h['pipeline_s_per_crossing'] = {'median': get(p, 'default', 'median_s'),
                                'max': get(p, 'default', 'max_s'),
                                'first_call': get(p, 'default', 'first_call_s')}
t = benches.get('transport', {})
h['transport_highest_lossless_rtf'] = {
    k: get(t, 'subscribers', k, 'highest_lossless_rtf') for k in ('listener', 'plain')
    if get(t, 'subscribers', k) is not None}
r = benches.get('recorder', {})
h['recorder_bench'] = {'nominal_lost': get(r, 'nominal', 'lost'),
                       'nominal_cpu_share': get(r, 'nominal', 'recorder_cpu_share'),
                       'max_rate_without_loss_hz_per_imu_topic':
                           get(r, 'max_rate_without_loss_hz_per_imu_topic')}
if 'replay' in benches:
    h['replay_bench_x_real_time'] = {'best': get(benches['replay'], 'x_real_time'),
                                     'median': get(benches['replay'], 'x_real_time_median'),
                                     'target': 100}
h['graph'] = get(benches.get('graph'), 'headline')
doc = {'headline': h, 'run': meta, 'load_avg_at_end': [round(x, 2) for x in os.getloadavg()],
       'benches': benches}
print(json.dumps(doc, indent=1))
PY
