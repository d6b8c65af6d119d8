# Copyright 2026 thermal_piml_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
`thermal-piml bench`: a short run writes every requested figure.

Timings are not asserted: they are benchmarks, reported in the README.
"""
import json
import math
import subprocess
import sys

from thermal_piml_ros.geometry.spacecraft_parser import load_spacecraft


def test_bench_writes_the_requested_figures(tmp_path):
    out = tmp_path / 'bench.json'
    r = subprocess.run([sys.executable, '-m', 'thermal_piml_ros.cli', 'bench', '--repeats', '2',
                        '--only', 'lf,piml-a,new-nodalization', '--json', str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    d = json.loads(out.read_text())
    for key in ('lf_ms', 'piml_a_ms', 'piml_new_nodalization_ms'):
        assert math.isfinite(d[key]) and d[key] > 0, key
    assert 'hf_ms' not in d and d['statistic'] == 'median' and d['repeats'] == 2
    sc = load_spacecraft()
    fewest = sc.node_total((sc.node_limits.min,) * len(sc.surfaces))
    assert fewest <= d['piml_a_nodes'] <= sc.n_dense and d['machine']['cores'] >= 1
