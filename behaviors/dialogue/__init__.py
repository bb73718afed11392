"""Dialogue stage: understand the request, ask back, confirm, speak.

``parse`` and ``resolve`` are plain algorithm modules (no py_trees); ``behaviours`` holds the
py_trees behaviours that drive them against the HAL's speech devices.
"""
