"""What coordinator and workers both need: problem model, scene and robot description,
collision world, wire messages, Zenoh keys, config and errors.

This package never imports :mod:`folifarm.coordinator` or :mod:`folifarm.workers`.
"""
