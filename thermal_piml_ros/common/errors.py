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

"""The one-line error text every command and service reports."""
from __future__ import annotations


def one_line(exc: BaseException) -> str:
    """
    First line of ``str(exc)``, or the exception's type name when it has no text.

    An ``(errno, text)`` pair (``OverflowError: (34, 'Numerical result out of range')``)
    gives its text; an arithmetic error says so (``numerical overflow: ...``).
    """
    args = getattr(exc, 'args', ())
    if len(args) == 2 and isinstance(args[0], int) and isinstance(args[1], str):
        text = args[1].strip()
    else:
        text = str(exc).strip()
    text = text.splitlines()[0] if text else type(exc).__name__
    if isinstance(exc, OverflowError):
        return f'numerical overflow: {text}'
    if isinstance(exc, ArithmeticError):
        return f'arithmetic error ({type(exc).__name__}): {text}'
    return text
