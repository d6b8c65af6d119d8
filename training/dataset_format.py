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
The sample file: one ``.npz`` holding every sample and its metadata.

A sample is (initial dense temperatures, dense loads at that time, dense
temperatures after the horizon) plus orbit number, beta and orbit angle
(SPEC section 7). Even orbit numbers are the training split, odd ones the
held-out (test) split, as in the paper.

Arrays (S samples, N dense nodes):
  T0 (S, N) K, Q (S, N) W, T_target (S, N) K, orbit (S,) int, beta_deg (S,),
  orbit_angle_deg (S,), time_s (S,), source (S,) str ('python' | 'td' | 'sensors').
  Samples of source ``sensors`` (``dataset --truth-sensors``) hold NaN in T0 and
  T_target at the nodes no sensor observes: only ``calibrate`` reads such a file
  (:func:`load_dataset` with ``unobserved=True``); everything else refuses it.
Metadata (JSON string under ``meta``): spacecraft_sha256, spacecraft_name, horizon_s,
  sources, created_by (the command line), created_at, n_dense, surface_names,
  synthetic_td (True when TD samples come from the reference solver).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import json

import numpy as np

from thermal_piml_ros.common.io_utils import atomic_path

ARRAYS = ('T0', 'Q', 'T_target', 'orbit', 'beta_deg', 'orbit_angle_deg', 'time_s', 'source')


@dataclass
class Dataset:
    T0: np.ndarray
    Q: np.ndarray
    T_target: np.ndarray
    orbit: np.ndarray
    beta_deg: np.ndarray
    orbit_angle_deg: np.ndarray
    time_s: np.ndarray
    source: np.ndarray
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.T0)

    @property
    def is_train(self) -> np.ndarray:
        return self.orbit % 2 == 0

    def subset(self, mask) -> 'Dataset':
        mask = np.asarray(mask)
        return Dataset(*(getattr(self, k)[mask] for k in ARRAYS), meta=dict(self.meta))

    def split(self, name: str) -> 'Dataset':
        """'train' (even orbits) or 'test' (odd orbits, held out)."""
        if name not in ('train', 'test'):
            raise ValueError(f'unknown split {name!r}')
        return self.subset(self.is_train if name == 'train' else ~self.is_train)

    def by_source(self, source: str) -> 'Dataset':
        return self.subset(self.source == source)


def save_dataset(path, ds: Dataset) -> None:
    """Write atomically (temp file + rename)."""
    arrays = {k: np.asarray(getattr(ds, k)) for k in ARRAYS}
    arrays['source'] = arrays['source'].astype('U16')
    with atomic_path(path, suffix='.npz') as tmp:
        with open(tmp, 'wb') as fh:
            np.savez(fh, meta=np.array(json.dumps(ds.meta)), **arrays)


def load_dataset(path, unobserved: bool = False) -> Dataset:
    """
    Load the dataset of ``path`` (ValueError: one line).

    One with unobserved (NaN) nodes only when ``unobserved`` (the calibration path).
    """
    ds = _load(path)
    if not unobserved:
        bad = ~(np.isfinite(ds.T0).all(axis=1) & np.isfinite(ds.T_target).all(axis=1))
        if bad.any():
            raise ValueError(f'dataset {path}: {int(bad.sum())} of {len(ds)} samples have '
                             f'unobserved (NaN) nodes (sensor readings as truth): usable by '
                             f'calibrate, not here')
    return ds


def _load(path) -> Dataset:
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ARRAYS + ('meta',) if k not in z.files]
            if missing:
                raise ValueError(f'dataset {path}: missing arrays {", ".join(missing)}')
            data = {k: z[k] for k in ARRAYS}
            meta = json.loads(str(z['meta']))
    except (OSError, EOFError) as exc:
        raise ValueError(f'dataset {path}: cannot read ({exc})') from None
    except Exception as exc:     # zipfile.BadZipFile, pickle refusals, ...
        if isinstance(exc, ValueError):
            raise
        raise ValueError(f'dataset {path}: not a dataset file ({type(exc).__name__})') from None
    return Dataset(**data, meta=meta)
