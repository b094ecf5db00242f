"""
JSON from the network, for error messages that name what was wrong (no state, no I/O).

Both phone sources (Sensor Logger's push bodies, phyphox's answers) decode with :func:`load`
and describe an offending value with :func:`show`; each wraps the :class:`ValueError` into its
own error with the place (``payload[3].time``, ``/get: buffer.accX``).
"""

from __future__ import annotations

import json
from typing import Any

#: Characters of an offending value shown in a message.
SHOW_MAX = 60


def show(value: Any) -> str:
    """Return a short one-line description of a JSON value for a message."""
    if isinstance(value, dict):
        keys = list(value)[:6]
        more = ', ...' if len(value) > len(keys) else ''
        return f'an object with keys [{", ".join(repr(k)[:20] for k in keys)}{more}]'
    if isinstance(value, list):
        return f'a list of {len(value)} item' + ('' if len(value) == 1 else 's')
    if isinstance(value, str):
        text = repr(value[:SHOW_MAX])
        return text + ('...' if len(value) > SHOW_MAX else '')
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    text = repr(value)
    return text[:SHOW_MAX] + ('...' if len(text) > SHOW_MAX else '')


def load(body: bytes) -> Any:
    """
    Return the JSON document in ``body``.

    :raises ValueError: empty, not UTF-8 (or -16/-32) text, not JSON, or nested too deeply;
        the message says which and where (line, column, the text near it).
    """
    if not body or not body.strip():
        raise ValueError('empty')
    try:
        return json.loads(body)
    except json.JSONDecodeError as err:
        near = err.doc[max(err.pos - 20, 0):err.pos + 20]
        raise ValueError(f'not valid JSON ({err.msg} at line {err.lineno} column {err.colno}, '
                         f'near {near!r})') from err
    except UnicodeDecodeError as err:
        raise ValueError(f'not UTF-8 text ({err.reason} at byte {err.start})') from err
    except RecursionError as err:
        raise ValueError('JSON nested too deeply') from err
