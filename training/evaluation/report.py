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

"""The Markdown evaluation report (``models/report/report.md``) and the data-source labels."""
from __future__ import annotations

from thermal_piml_ros.training.td_csv import SYNTHETIC

TD_LABEL = SYNTHETIC
PY_LABEL = 'python-sim data (HF recordings)'


def source_label(source: str) -> str:
    return TD_LABEL if source == 'td' else PY_LABEL


def markdown_report(results: dict, dataset_path: str, sc) -> str:
    lines = ['# thermal_piml_ros evaluation', '',
             f'Dataset: `{dataset_path}`; spacecraft `{sc.name}` (sha256 {sc.sha256[:12]}); '
             f'held-out odd orbits; horizon {sc.solver.horizon:g} s.', '']
    if not all(res.get('physics_floor', True) for res in results.values()):
        lines += ['**The PIML models are evaluated without their physics floor** (`--no-floor`: '
                  'the networks alone; the served models have it).', '']
    for source, res in results.items():
        label = res['dataset_label']
        if 'models' not in res:          # the OOD suite only
            lines += [f'## {label}', '']
            lines += ood_section(res['ood'], source)
            continue
        lines += [f'## {label} ({res["samples"]} held-out samples, orbits '
                  f'{", ".join(map(str, res["orbits"]))})', '']
        if source == 'td':
            lines += ['All numbers and figures in this section are on the **synthetic '
                      "TD-format dataset** (the package's reference solver, not Thermal "
                      'Desktop).', '']
        rng = res.get('training_beta_range_deg')
        lines += ['| model | MAE (K) | RMSE (K) | MAE inside the training beta range (K) | '
                  'median nodes | ms / sample |', '| --- | --- | --- | --- | --- | --- |']
        rows = list(res['models'].items()) + [(f'{k} (reference)', v)
                                              for k, v in res.get('reference_models',
                                                                  {}).items()]
        for name, m in rows:
            inr = m.get('mae_in_training_beta_range_K')
            inr = f'{inr:.4f}' if inr is not None else '-'
            lines.append(f'| {name} | {m["mae_K"]:.4f} | {m["rmse_K"]:.4f} | {inr} | '
                         f'{m["median_nodes"]:.0f} | {m["ms_per_sample"]:.2f} |')
        if rng:
            n_in = res['samples_in_training_beta_range']
            lines += ['', f'"Inside the training beta range": the {n_in} held-out samples whose '
                      f"beta lies within the training orbits' [{rng[0]:g}, {rng[1]:g}] deg "
                      '(the others are an extrapolation in beta).']
        if res.get('unavailable'):
            why = '; '.join(f'{k}: {v}' for k, v in res['unavailable'].items())
            lines += ['', f'Not evaluated: {why}']
        lines += ['', '### MAE per surface (K)', '',
                  '| surface | ' + ' | '.join(res['models']) + ' |',
                  '| --- | ' + ' | '.join('---' for _ in res['models']) + ' |']
        for s in sc.surface_names:
            lines.append(f'| {s} | ' + ' | '.join(f'{m["mae_by_surface_K"][s]:.4f}'
                                                  for m in res['models'].values()) + ' |')
        if 'rollout' in res:
            r = res['rollout']
            lines += ['', f'### Full-orbit rollout (beyond the paper): {r["steps"]} chained '
                      f'{r["horizon_s"]:g} s predictions over orbit {r["orbit"]} '
                      f'(beta {r["beta_deg"]:.1f} deg), against the HF rollout', '',
                      '| model | mean MAE over the orbit (K) | MAE at the end (K) |',
                      '| --- | --- | --- |']
            for n, v in r['mae_K'].items():
                lines.append(f'| {n} | {v:.4f} | {r["final_mae_K"][n]:.4f} |')
        if res.get('figures'):
            lines += ['']
            captions = {'surface_mae': 'Per-surface MAE of every model',
                        'nodalization_histogram': 'Nodalizations chosen per surface',
                        'orbit_error': 'Error over one held-out orbit near beta 45 deg',
                        'contours': 'Predicted vs truth per surface, one unseen sample',
                        'rollout': 'Full-orbit rollout error'}
            for key, fname in res['figures'].items():
                lines += [f'![{captions.get(key, key)} -- {label}]({fname})', '']
        lines.append('')
        if 'ood' in res:
            lines += ood_section(res['ood'], source)
    lines += ['Timing: median wall time of one single-sample prediction after warm-up on '
              'this machine (the physics models include down/up-sampling).', '']
    return '\n'.join(lines)


def _cell(m: dict, key: str, worse: bool) -> str:
    if 'failed' in m:
        return '**failed**'
    text = f'{m[key]:.3f}'
    return f'**{text}**' if worse else text


def ood_section(ood: dict, source: str) -> list:
    """Return the Markdown lines of the out-of-distribution suite of one source."""
    cases = ood['cases']
    names = list(ood['summary'])
    lines = ['### Out-of-distribution suite (beyond the held-out orbits)', '',
             f'Truth: {ood["truth"]}. Step cases hold their loads (and dissipation) and are '
             f'compared at {", ".join(f"{h:g}" for h in ood["horizons_s"])} s; orbit cases '
             f'follow the orbit and are compared every {ood["output_interval_s"]:g} s. '
             'Learned models chain their 50 s horizon; hf and lf step to the horizon. '
             '**Bold**: worse than lf on that case.', '']
    if source == 'td':
        lines += ['These cases are run against the reference solver of the **synthetic '
                  'TD-format dataset**, with the models trained on it.', '']
    check = ood.get('distribution_check')
    head = '| case | ' + ' | '.join(names) + ' |'
    sep = '| --- | ' + ' | '.join('---' for _ in names) + ' |'
    extra = (f' training distance (held-out samples: up to '
             f'{check["heldout_max_distance"]:.2f}) |') if check else ''
    lines += ['MAE (K):', '', head + extra, sep + (' --- |' if check else '')]
    for case, c in cases.items():
        row = f'| {case} | ' + ' | '.join(
            _cell(c['models'][n], 'mae_K', n in c['worse_than_lf']) for n in names) + ' |'
        if check:
            row += f' {c["training_distance"]:.1f}' + \
                ('' if c['outside_training'] else ' (inside)') + ' |'
        lines.append(row)
    lines += ['', 'Error of the surface extremes, worst over surfaces (and rows): '
              '|max pred - max truth| / |min pred - min truth| (K):', '', head, sep]
    for case, c in cases.items():
        lines.append(f'| {case} | ' + ' | '.join(
            '**failed**' if 'failed' in c['models'][n] else
            f'{c["models"][n]["surface_max_err_K"]:.2f} / '
            f'{c["models"][n]["surface_min_err_K"]:.2f}' for n in names) + ' |')
    lines += ['', '| model | mean MAE (K) | worst MAE (K) | cases worse than lf | failed | '
              'worst surface-max error (K) | worst surface-min error (K) |',
              '| --- | --- | --- | --- | --- | --- | --- |']
    for n, m in ood['summary'].items():
        def f(key):
            return '-' if m[key] is None else f'{m[key]:.3f}'
        lines.append(f'| {n} | {f("mean_mae_K")} | {f("max_mae_K")} | {m["worse_than_lf"]} '
                     f'of {m["cases"] + m["failed"]} | {m["failed"]} | '
                     f'{f("max_surface_max_err_K")} | {f("max_surface_min_err_K")} |')
    lines += ['', 'The cases:', '']
    seen = set()
    for case, c in cases.items():
        if c['scenario'] not in seen:
            seen.add(c['scenario'])
            text = c['description'].rsplit('; ', 1)[0] if not c['orbit'] else c['description']
            lines.append(f'* `{c["scenario"]}`: {text}.')
    if ood.get('skipped'):
        lines += [''] + [f'* not run, `{k}`: {v}' for k, v in ood['skipped'].items()]
    if check:
        lines += ['', f'Training distance: {check["method"]} (the held-out samples: median '
                  f'{check["heldout_median_distance"]:.2f}, largest '
                  f'{check["heldout_max_distance"]:.2f}; {check["training_samples"]} training '
                  'samples).']
    lines.append('')
    return lines
