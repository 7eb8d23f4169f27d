"""What coordinator and workers both need: problem model, scene and robot description,
collision world, wire messages, Zenoh keys, config and errors.

This package never imports :mod:`folifarm.coordinator` or :mod:`folifarm.workers`.
"""

from folifarm.shared.numba_cache import configure as _configure_numba_cache

_configure_numba_cache()
