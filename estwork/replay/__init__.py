"""Replay of logs through filters and delay strategies (DESIGN §5).

Seams: :class:`Replayer` (the loop body, also driven live), the :class:`Recorder`
protocol (who receives results), :data:`BACKENDS` (whole-loop implementations over
:class:`ReplayInputs`), and the strategy registry of :mod:`estwork.oosm`.
"""

from __future__ import annotations

from estwork.replay.backends import BACKENDS, DEFAULT_BACKEND, Backend, ReplayJob, register_backend
from estwork.replay.engine import replay
from estwork.replay.estimates import DivergenceError, Estimates
from estwork.replay.inputs import ReplayInputs, prepare_inputs
from estwork.replay.recorders import CompensatedRecorder, InnovationRecorder, OnlineRecorder, Recorder
from estwork.replay.stats import ReplayStats
from estwork.replay.stepper import Replayer

__all__ = [
    "BACKENDS",
    "DEFAULT_BACKEND",
    "Backend",
    "CompensatedRecorder",
    "DivergenceError",
    "Estimates",
    "InnovationRecorder",
    "OnlineRecorder",
    "Recorder",
    "ReplayInputs",
    "ReplayJob",
    "ReplayStats",
    "Replayer",
    "prepare_inputs",
    "register_backend",
    "replay",
]
