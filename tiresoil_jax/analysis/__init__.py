"""Workflows on top of the vehicle: the batched parameter sweep with its on-disk output
(``_sweep``), the soil calibration from measured ground rolls (``_calibrate``) and result
frames (``_frames``). I/O lives here and in ``cli``, never in jitted code.
"""
